# The thesis's step counts (up to ~400k actions per run, T = 1000). The thesis stopped a run
# at convergence (10 successful training episodes in a row): +budget.stop_after_successes=10.
name: thesis
frames: 400000
init_random_frames: 5000
frames_per_batch: 200
updates_per_batch: 50
max_steps: 1000
eval_every: 25000         # frames between periodic evaluations
eval_episodes_periodic: 3
eval_episodes: 11
exploration_frames: 100000   # DQN/DRQN: frames over which epsilon anneals from 1 to 0.05
