# A few hundred frames: for tests and CI.
name: smoke
frames: 400
init_random_frames: 80
frames_per_batch: 40
updates_per_batch: 5
max_steps: 100          # episode length T for this budget
eval_every: 200         # frames between periodic evaluations
eval_episodes_periodic: 1
eval_episodes: 2
exploration_frames: 200   # DQN/DRQN: frames over which epsilon anneals from 1 to 0.05
