# goal_dqn in at most 3 hours on one core of a 2-core host: frames are goal decisions (one
# decision drives up to algo.decide_every control steps).
name: explorer_full
frames: 120000
init_random_frames: 0
frames_per_batch: 32
updates_per_batch: 8
max_steps: 2500         # control steps per training episode (T): 25 per m² of the largest plan
eval_every: 12000
eval_episodes_periodic: 10
eval_episodes: 20
exploration_frames: 30000
