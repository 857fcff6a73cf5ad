# python -m mapexplore: the main job. Until the learning agents land it drives a scripted
# wall-avoiding explorer through the floor plan and writes its map, trajectory and a GIF.
defaults:
  - env: default
  - slam: ground_truth
  - reward: curiosity
  - _self_

seed: 0
episode:
  max_steps: 1000              # T: truncation
  completeness_threshold: 0.93 # C: success and termination
  l_min: 0.2                   # crash threshold on the nearest lidar range (m)
features:
  parts: [lidar, pose, prev_action, completeness_remaining, steps_remaining]  # eq. 4.10
  lidar_beams: 80
  local_map_size: 0            # > 0: also a local map crop (cells) around the pose, for CNNs
  local_map_stride: 2
rollout:
  steps: 300          # control steps (0.2 s each)
  gif: true           # write episode.gif
  frame_every: 2      # keep every k-th frame in the GIF
  scale: 40           # pixels per metre in images

hydra:
  run:
    dir: runs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: runs/multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
