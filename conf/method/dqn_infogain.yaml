# @package _global_
# DQN with the infogain reward: one arm of a study (conf/experiment/*).
defaults:
  - override /algo: dqn
  - override /reward: infogain
