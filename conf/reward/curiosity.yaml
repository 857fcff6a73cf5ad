# Episodic curiosity (thesis Algorithm 1, eq. 4.6). k: 0.8 m on maze, 1.8 m on apartment.
defaults:
  - baseline
  - _self_
terms:
  curiosity:
    _target_: mapexplore.rewards.Curiosity
    k: 0.8
    alpha: 1.0
    wall_margin: 0.3
    adaptive_k: null
