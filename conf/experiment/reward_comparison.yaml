# @package _global_
# Thesis §5.1-5.3: DDPG with each reward structure on maze and apartment, trained then
# evaluated 11 times from the training start, plus the frontier explorer on each plan.
#   python -m mapexplore +experiment=reward_comparison -m [budget=thesis]
defaults:
  - /method: ddpg_curiosity
study: reward_comparison
mode: train
resume: true
hydra:
  sweeper:
    params:
      method: ddpg_baseline,ddpg_oracle,ddpg_infogain,ddpg_curiosity,frontier
      env.floorplan: maze,apartment
      seed: 0,1,2
