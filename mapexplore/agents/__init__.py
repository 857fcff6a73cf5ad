"""Agents: DDPG (the thesis's), DQN, DRQN and the goal-choosing DQN (``goal_dqn``):
``AGENTS`` maps ``algo.name`` to (agent, params)."""

from mapexplore.agents.ddpg import DDPGAgent, DDPGParams
from mapexplore.agents.dqn import DQNAgent, DQNParams
from mapexplore.agents.drqn import DRQNAgent, DRQNParams
from mapexplore.agents.goal_dqn import GoalDQNAgent, GoalDQNParams

AGENTS = {
    "ddpg": (DDPGAgent, DDPGParams),
    "dqn": (DQNAgent, DQNParams),
    "drqn": (DRQNAgent, DRQNParams),
    "goal_dqn": (GoalDQNAgent, GoalDQNParams),
}

__all__ = [
    "AGENTS",
    "DDPGAgent",
    "DDPGParams",
    "DQNAgent",
    "DQNParams",
    "DRQNAgent",
    "DRQNParams",
    "GoalDQNAgent",
    "GoalDQNParams",
]
