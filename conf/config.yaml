# python -m mapexplore: the main job. Until the learning agents land it drives a scripted
# wall-avoiding explorer through the floor plan and writes its map, trajectory and a GIF.
defaults:
  - env: default
  - slam: ground_truth
  - _self_

seed: 0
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
