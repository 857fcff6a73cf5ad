# The learned goal-choosing explorer: DQN over masked frontier candidates, one decision per
# goal, the frontier explorer's planner and pure pursuit driving (mapexplore/envs/decision.py).
# Every parameter, its default and meaning: mapexplore/agents/goal_dqn.py (GoalDQNParams).
defaults:
  - goal_dqn_schema
  - _self_
eps_annealing_steps: ${budget.exploration_frames}
