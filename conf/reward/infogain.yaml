# Information gain (thesis eq. 4.5): entropy reduction of the SLAM map.
defaults:
  - baseline
  - _self_
terms:
  information_gain:
    _target_: mapexplore.rewards.InformationGain
    zeta: 0.005
