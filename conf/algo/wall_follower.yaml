# The scripted wall-avoiding explorer (mapexplore/rollout.py, WallAvoider) as a test entrant:
# heads for the longest free direction ahead, turns away when blocked. Not trained: mode=eval
# (or mode=train, which only tests it). Parameters: WallFollowerParams.
defaults:
  - wall_follower_schema
  - _self_
