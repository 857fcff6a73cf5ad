# @package _global_
# DRQN with the baseline reward: one arm of a study (conf/experiment/*).
defaults:
  - override /algo: drqn
  - override /reward: baseline
