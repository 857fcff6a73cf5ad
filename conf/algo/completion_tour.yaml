# The tour explorer over a learned map completion (mapexplore/agents/tour.py): at each
# decision a set-cover tour of viewpoints over the SLAM map and, within `horizon` m of its
# known cells, the completion's prediction of the rest; the frontier explorer's planner and
# pure pursuit drive to its first stop. Not trained here: the completion is fitted by
# analysis/map_completion.py (its weights: analysis/weights/, their commands beside their
# results). completion='' takes every unknown cell within the horizon as free.
# Every parameter, its default and meaning: mapexplore/agents/tour.py (TourParams).
defaults:
  - completion_tour_schema
  - _self_
# The default: the first completion fitted on the benchmark sensor's maps
# (analysis/results/explorer/map_completion_range35), a path from the repository root.
completion: analysis/weights/completion_range35_s0.pt
