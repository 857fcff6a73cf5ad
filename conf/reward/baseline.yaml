# Baseline (thesis eq. 4.2): only the sparse terminal terms.
_target_: mapexplore.rewards.Reward
exclusive: true   # eq. 4.1: completed, else crashed, else the dense terms
terms:
  map_completed:
    _target_: mapexplore.rewards.MapCompleted
    value: 200.0
    threshold: ${episode.completeness_threshold}
  crashed:
    _target_: mapexplore.rewards.Crashed
    value: -1.0
    l_min: ${episode.l_min}
