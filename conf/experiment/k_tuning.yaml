# @package _global_
# Thesis §4.2.4 / §6.2.2: the curiosity reward's novelty distance k (m) and bonus alpha on maze.
defaults:
  - /method: ddpg_curiosity
study: k_tuning
mode: train
resume: true
env:
  floorplan: maze
hydra:
  sweeper:
    params:
      reward.terms.curiosity.k: 0.4,0.8,1.2,1.8
      reward.terms.curiosity.alpha: 5.0,10.0,20.0
      seed: 0,1,2
