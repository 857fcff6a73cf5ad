# @package _global_
# Thesis §5.5 (Table 5.2): curiosity trained on apartment from a uniformly drawn start with
# random orientation vs from the fixed start, evaluated on apartment and apartment2.
defaults:
  - /method: ddpg_curiosity
study: random_start
mode: train
resume: true
env:
  floorplan: apartment
eval:
  plans: [apartment, apartment2]
  starts: all
  repeats: 3
hydra:
  sweeper:
    params:
      env.start: first,uniform
      seed: 0,1,2
