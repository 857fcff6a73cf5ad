# DQN on six discrete actions: linear {0, linear_k} x angular {-angular_k, 0, angular_k}.
# Every parameter, its default and meaning: mapexplore/agents/dqn.py (DQNParams).
defaults:
  - dqn_schema
  - _self_
eps_annealing_steps: ${budget.exploration_frames}  # half of budget=short; 100k at budget=thesis
