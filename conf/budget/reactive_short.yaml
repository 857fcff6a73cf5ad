# The reactive entrant on generated plans in about 15 minutes here: frames are control steps.
name: reactive_short
frames: 60000
init_random_frames: 2000
frames_per_batch: 200
updates_per_batch: 25
max_steps: 1000
eval_every: 15000
eval_episodes_periodic: 5
eval_episodes: 10
exploration_frames: 30000
