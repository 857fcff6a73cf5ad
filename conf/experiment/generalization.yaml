# @package _global_
# Thesis §5.4 (Table 5.1): DDPG with each reward trained on apartment (Env1), each policy then
# evaluated on apartment2 (Env2, never seen) and on apartment itself, from all 4 starts x 3.
defaults:
  - /method: ddpg_curiosity
study: generalization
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
      method: ddpg_baseline,ddpg_oracle,ddpg_infogain,ddpg_curiosity,frontier
      seed: 0,1,2
