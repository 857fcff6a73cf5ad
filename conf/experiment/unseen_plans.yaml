# @package _global_
# The unseen-plans benchmark: every entrant on the first 100 test plans of each generated
# family (mapexplore/floorplan/generate.py), one seeded start each, with the TurtleBot3
# LDS-01's 3.5 m range and range noise (σ = 0.015 m: its datasheet's ±15 mm accuracy up to
# 0.5 m, about 1-2 % beyond), T = 25 control steps (5 s) per m² of free area, at least 100.
#   python -m mapexplore +experiment=unseen_plans -m
#   python -m mapexplore +experiment=unseen_plans algo=wall_follower eval.generated_family=rooms
# A checkpoint is an entrant too: add checkpoint=PATH (its algo is read from it).
defaults:
  - override /algo: nearest_frontier
study: unseen_plans
mode: eval
resume: true                 # a killed job starts clean when the sweep runs again
env:
  lidar:
    max_range: 3.5
    noise_std: 0.015
eval:
  generated_family: rooms
  generated_split: test
  generated_count: 100
  starts: first
  repeats: 1
  gif: none
  steps_per_m2: 25
hydra:
  sweeper:
    params:
      algo: nearest_frontier,frontier,wall_follower
      eval.generated_family: rooms,dungeon
