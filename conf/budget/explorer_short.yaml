# goal_dqn in about 15 minutes on one core of a 2-core laptop-class host: frames are goal
# decisions (one decision drives up to algo.decide_every control steps).
name: explorer_short
frames: 12000
init_random_frames: 0
frames_per_batch: 32
updates_per_batch: 8
max_steps: 2500         # control steps per training episode (T): 25 per m² of the largest plan
eval_every: 3000
eval_episodes_periodic: 10
eval_episodes: 10
exploration_frames: 4000
