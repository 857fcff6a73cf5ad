# @package _global_
# The built-in plans (maze, apartment, apartment2) from every one of their starts, with the
# unseen-plans benchmark's sensor and T: a leaderboard of its own, each plan a "family".
#   python -m mapexplore +experiment=builtin_plans -m
#   python -m mapexplore +experiment=builtin_plans algo=goal_dqn checkpoint=PATH -m
defaults:
  - unseen_plans
  - _self_
study: builtin_plans
eval:
  generated_family: null
  starts: all
  repeats: 1
hydra:
  sweeper:
    params:
      algo: nearest_frontier,frontier
      eval.generated_family: "null"
      env.floorplan: maze,apartment,apartment2
