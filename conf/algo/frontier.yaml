# Frontier exploration (Yamauchi 1997; thesis §2.5), mapexplore/agents/frontier.py. Not
# trained: mode=train runs its evaluation so sweeps can mix it with the agents. The
# explore_lite knobs: min_frontier_size, potential_scale, gain_scale, progress_timeout
# (control steps of 0.2 s) and planner_every (steps between re-plans).
name: frontier
min_frontier_size: 0.3     # m of frontier cells
potential_scale: 3.0       # weight of the path length to a region (m)
gain_scale: 1.0            # weight of the region's size (m)
progress_timeout: 50       # steps without min_progress towards the goal: blacklist it
min_progress: 0.05         # m
planner_every: 5           # steps between re-plans
inflation_margin: 0.04     # m beyond the robot radius that paths may not enter
wall_clearance: 0.35       # m within which cells cost more (keeps paths off the walls)
wall_cost: 6.0
lookahead: 0.3             # m, pure pursuit
goal_tolerance: 0.15       # m
rotate_threshold: 0.8      # rad of heading error above which it turns on the spot
blacklist_radius: 0.3      # m around a blacklisted goal
heading_gain: 2.5          # rad/s per rad of heading error
linear_speed: null         # m/s (null: the robot's max_linear)
angular_speed: null        # rad/s (null: the robot's max_angular)
