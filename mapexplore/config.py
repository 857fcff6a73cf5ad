"""Config helpers shared by the Hydra app, the tests and notebooks.

``${novelty_k:${env.floorplan}}`` resolves to the thesis's curiosity novelty distance for a
built-in plan (Table B.1: 0.8 m on Maze, 1.8 m on the apartments) and to 0.8 m for any other
plan; override ``reward.terms.curiosity.k`` to choose another.
"""

from __future__ import annotations

from omegaconf import OmegaConf

THESIS_NOVELTY_K = {"maze": 0.8, "apartment": 1.8, "apartment2": 1.8}
DEFAULT_NOVELTY_K = 0.8


def novelty_k(floorplan: str) -> float:
    """The thesis's novelty distance ``k`` for ``floorplan`` (a name or a path)."""
    return THESIS_NOVELTY_K.get(str(floorplan), DEFAULT_NOVELTY_K)


def register_resolvers() -> None:
    OmegaConf.register_new_resolver("novelty_k", novelty_k, replace=True)
