# Occupancy mapping on the dead-reckoned odometry pose.
_target_: mapexplore.slam.mappers.OdometryMapper
_partial_: true
grid:
  _target_: mapexplore.slam.grid.GridParams
  l_occ: 0.85
  l_free: -0.4
  l_clamp: 6.0
  occupancy_threshold: 0.6
