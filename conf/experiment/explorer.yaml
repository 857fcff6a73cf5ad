# @package _global_
# The learned goal-choosing explorer (algo=goal_dqn) trained on the generator's rooms train
# split, eight robots each in its own plan, tested during training on the val split, with the
# unseen-plans benchmark's sensor (3.5 m range, σ = 0.015 m). Budgets: explorer_smoke (CI),
# explorer_short (≈ 15 min here, the default), explorer_full (≤ 3 h here).
#   python -m mapexplore +experiment=explorer -m
#   python -m mapexplore +experiment=explorer budget=explorer_full -m
# Then each run's latest.pt is an entrant of the benchmark (+experiment=unseen_plans).
defaults:
  - override /algo: goal_dqn
  - override /budget: explorer_short
study: explorer
mode: train
resume: true
env:
  floorplan: gen:rooms/train
  start: random
  lidar:
    max_range: 3.5
    noise_std: 0.015
train:
  num_envs: 8
  val_floorplan: gen:rooms/val
  best_by: path           # best.pt: the val test with the shortest mean path at C
eval:
  gif: best
hydra:
  sweeper:
    params:
      seed: 0,1,2
