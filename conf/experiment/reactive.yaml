# @package _global_
# The thesis's own question on many plans: its reactive DDPG agent (its action space, the
# curiosity reward) given map input, a 32 x 32 crop of the SLAM map (3.2 m around the robot)
# read by a CNN, trained on the generator's rooms train split like the goal-choosing
# explorer (+experiment=explorer), tested on the val split, the benchmark's sensor.
#   python -m mapexplore +experiment=reactive -m
#   python -m mapexplore +experiment=reactive reward=infogain -m
defaults:
  - override /algo: ddpg
  - override /budget: reactive_short
study: reactive
mode: train
resume: true
env:
  floorplan: gen:rooms/train
  start: random
  lidar:
    max_range: 3.5
    noise_std: 0.015
features:
  parts: [lidar, pose, prev_action, completeness_remaining, steps_remaining, local_map]
  local_map_size: 64
  local_map_stride: 2
algo:
  map_side: 32
train:
  num_envs: 8
  val_floorplan: gen:rooms/val
hydra:
  sweeper:
    params:
      seed: 0,1,2
