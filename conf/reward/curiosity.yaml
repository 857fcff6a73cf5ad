# Episodic curiosity (thesis Algorithm 1, eq. 4.6). k follows the plan as in the thesis
# (0.8 m on maze, 1.8 m on apartment and apartment2, 0.8 m elsewhere) unless overridden.
# The thesis does not list alpha; its maze test reward (257.9 = 200 for the map + curiosity
# - 7 crash steps) puts a mapping episode's curiosity at ~65. With alpha = 1 a mapping run of
# our maze earns ~6 (frontier, entrance start), far below the crash penalty of a bad episode;
# alpha = 10 gives ~56 and puts curiosity on the oracle's and information gain's scale.
defaults:
  - baseline
  - _self_
terms:
  curiosity:
    _target_: mapexplore.rewards.Curiosity
    k: ${novelty_k:${env.floorplan}}
    alpha: 10.0       # bonus scale: a mapping run of maze earns ~60, as the thesis's agent did
    wall_margin: 0.3
    adaptive_k: null
