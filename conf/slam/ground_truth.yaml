# Occupancy mapping on the true pose (no localisation error).
_target_: mapexplore.slam.mappers.GroundTruthMapper
_partial_: true
grid:
  _target_: mapexplore.slam.grid.GridParams
  l_occ: 0.85
  l_free: -0.4
  l_clamp: 6.0
  occupancy_threshold: 0.6
