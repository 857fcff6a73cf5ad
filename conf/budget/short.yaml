# Minutes on a laptop.
name: short
frames: 20000
init_random_frames: 1000
frames_per_batch: 100
updates_per_batch: 25
max_steps: 400
eval_every: 5000         # frames between periodic evaluations
eval_episodes_periodic: 3
eval_episodes: 11
exploration_frames: 10000   # DQN/DRQN: frames over which epsilon anneals from 1 to 0.05
