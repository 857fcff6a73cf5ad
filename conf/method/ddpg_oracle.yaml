# @package _global_
# DDPG with the oracle reward: one arm of a study (conf/experiment/*).
defaults:
  - override /algo: ddpg
  - override /reward: oracle
