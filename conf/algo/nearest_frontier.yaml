# The nearest-frontier explorer (Yamauchi 1997): conf/algo/frontier.yaml with the frontier's
# size out of the score, so the goal is always the closest reachable frontier region.
# algo=frontier is the explore_lite-style utility (distance against frontier size).
defaults:
  - frontier
  - _self_
gain_scale: 0.0
