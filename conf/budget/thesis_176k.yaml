# The thesis's settings (T = 1000, 50 updates per 200 frames) stopped at 176,151 frames: the
# step at which the thesis's curiosity agent had converged on maze. Every reward gets the same
# budget, so a reward comparison at it asks which rewards have converged by then.
defaults:
  - thesis
  - _self_
name: thesis_176k
frames: 176151
