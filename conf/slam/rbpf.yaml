# Rao-Blackwellised particle filter, gmapping-like (mapexplore/slam/rbpf.py; thesis §2.4,
# Table B.1: 80 particles, a scan after 0.05 m or 0.05 rad, 0.05 m cells, threshold 0.6).
_target_: mapexplore.slam.rbpf.RBPFMapper
_partial_: true
particles: 80
linear_update: 0.05        # m of odometry before a scan is processed
angular_update: 0.05       # rad
resample_threshold: 0.5    # resample when N_eff < threshold * N (eq. 2.22)
motion: [0.03, 0.03, 0.03, 0.01]  # proposal's odometry noise: alpha1..alpha4 (rot/rot, rot/trans, trans/trans, trans/rot)
match_beams: 40            # beams scored by the scan matcher (evenly spaced of the 720)
kernel: 1                  # cells searched around each end point for an occupied cell
sigma: 0.05                # m: end-point likelihood width
gain: 3.0                  # weights: log w += log-likelihood / gain (smooths them)
linear_step: 0.05          # m: first hill-climbing step
angular_step: 0.05         # rad
refinements: 3             # step halvings
seed: ${seed}                 # the run's seed
grid:
  _target_: mapexplore.slam.grid.GridParams
  l_occ: 0.85
  l_free: -0.4
  l_clamp: 6.0
  occupancy_threshold: 0.6
