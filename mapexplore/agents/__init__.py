"""Agents: DDPG (the thesis's), DQN and DRQN; ``AGENTS`` maps ``algo.name`` to (agent, params)."""

from mapexplore.agents.ddpg import DDPGAgent, DDPGParams
from mapexplore.agents.dqn import DQNAgent, DQNParams
from mapexplore.agents.drqn import DRQNAgent, DRQNParams

AGENTS = {
    "ddpg": (DDPGAgent, DDPGParams),
    "dqn": (DQNAgent, DQNParams),
    "drqn": (DRQNAgent, DRQNParams),
}

__all__ = [
    "AGENTS",
    "DDPGAgent",
    "DDPGParams",
    "DQNAgent",
    "DQNParams",
    "DRQNAgent",
    "DRQNParams",
]
