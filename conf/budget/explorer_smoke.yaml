# goal_dqn at CI size: frames are goal decisions (one decision drives up to
# algo.decide_every control steps).
name: explorer_smoke
frames: 160
init_random_frames: 0
frames_per_batch: 16
updates_per_batch: 4
max_steps: 600          # control steps per training episode (T)
eval_every: 80
eval_episodes_periodic: 1
eval_episodes: 1
exploration_frames: 80
