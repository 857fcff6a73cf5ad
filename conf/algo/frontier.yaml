# Frontier exploration (Yamauchi 1997; thesis §2.5), mapexplore/agents/frontier.py. Not
# trained: mode=train runs its evaluation so sweeps can mix it with the agents. The
# explore_lite knobs: min_frontier_size, potential_scale, gain_scale, progress_timeout
# (control steps of 0.2 s) and planner_every (steps between re-plans).
# Every parameter, its default and meaning: mapexplore/agents/frontier.py (FrontierParams).
defaults:
  - frontier_schema
  - _self_
