"""Reward terms (thesis §4.2) and their weighted, piecewise composition."""

from mapexplore.rewards.terms import (
    AreaGain,
    Crashed,
    Curiosity,
    Idle,
    InformationGain,
    MapCompleted,
    RewardTerm,
    TimePenalty,
)
from mapexplore.rewards.transform import Reward, term_share

__all__ = [
    "AreaGain",
    "Crashed",
    "Curiosity",
    "Idle",
    "InformationGain",
    "MapCompleted",
    "Reward",
    "RewardTerm",
    "TimePenalty",
    "term_share",
]
