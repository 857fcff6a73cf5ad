# @package _global_
# Thesis §5.6 (Table 5.3): DDPG and DRQN with the baseline, oracle and information-gain
# rewards, trained on maze and evaluated on maze, apartment and apartment2.
defaults:
  - /method: ddpg_baseline
study: ddpg_vs_drqn
mode: train
resume: true
env:
  floorplan: maze
eval:
  plans: [maze, apartment, apartment2]
  starts: all
  repeats: 3
hydra:
  sweeper:
    params:
      method: ddpg_baseline,ddpg_oracle,ddpg_infogain,drqn_baseline,drqn_oracle,drqn_infogain
      seed: 0,1,2
