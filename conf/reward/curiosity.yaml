# Episodic curiosity (thesis Algorithm 1, eq. 4.6). k follows the plan as in the thesis
# (0.8 m on maze, 1.8 m on apartment and apartment2, 0.8 m elsewhere) unless overridden.
defaults:
  - baseline
  - _self_
terms:
  curiosity:
    _target_: mapexplore.rewards.Curiosity
    k: ${novelty_k:${env.floorplan}}
    alpha: 1.0
    wall_margin: 0.3
    adaptive_k: null
