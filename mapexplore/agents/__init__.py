"""Agents: DDPG (the thesis's) and DQN; ``AGENTS`` maps ``algo.name`` to (agent, params)."""

from mapexplore.agents.ddpg import DDPGAgent, DDPGParams
from mapexplore.agents.dqn import DQNAgent, DQNParams

AGENTS = {"ddpg": (DDPGAgent, DDPGParams), "dqn": (DQNAgent, DQNParams)}

__all__ = ["AGENTS", "DDPGAgent", "DDPGParams", "DQNAgent", "DQNParams"]
