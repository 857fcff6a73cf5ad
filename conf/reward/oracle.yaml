# Oracle (thesis eq. 4.3): newly discovered share of the plan, in percentage points.
defaults:
  - baseline
  - _self_
terms:
  area_gain:
    _target_: mapexplore.rewards.AreaGain
    scale: 100.0
