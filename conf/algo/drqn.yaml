# DRQN: DQN with an LSTM on the same six discrete actions, trained on sequences.
# Every parameter, its default and meaning: mapexplore/agents/drqn.py (DRQNParams).
defaults:
  - drqn_schema
  - _self_
eps_annealing_steps: ${budget.exploration_frames}  # half of budget=short; 100k at budget=thesis
