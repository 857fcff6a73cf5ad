# @package _global_
# The unseen-plans benchmark at CI size: 3 test plans of each family.
#   python -m mapexplore +experiment=unseen_plans_smoke -m
defaults:
  - unseen_plans
  - _self_
study: unseen_plans_smoke
eval:
  generated_count: 3
