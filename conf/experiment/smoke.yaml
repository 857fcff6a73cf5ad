# @package _global_
# Every kind of job the studies above run, on the smoke budget, one seed: DDPG and DRQN arms,
# the frontier arm, a fixed and a random start and transfer evaluation on a second plan.
# For CI:  python -m mapexplore +experiment=smoke -m
defaults:
  - /method: ddpg_curiosity
  - override /budget: smoke
study: smoke
mode: train
resume: true
eval:
  plans: [apartment2]
  starts: [entry, kitchen]
  repeats: 1
  gif: none
hydra:
  sweeper:
    params:
      method: ddpg_baseline,ddpg_curiosity,drqn_infogain,frontier
      env.start: first,uniform
