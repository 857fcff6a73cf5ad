# No scalar logger (episodes.csv and summary.json are always written).
_target_: null
