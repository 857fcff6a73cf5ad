# @package _global_
# The frontier explorer: the non-learning arm of a study (its training job only evaluates).
defaults:
  - override /algo: frontier
