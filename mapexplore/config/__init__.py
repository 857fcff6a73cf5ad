"""Config helpers shared by the Hydra app, the tests and notebooks.

``${novelty_k:${env.floorplan}}`` resolves to the thesis's curiosity novelty distance for a
built-in plan (Table B.1: 0.8 m on Maze, 1.8 m on the apartments) and to 0.8 m for any other
plan; override ``reward.terms.curiosity.k`` to choose another.

``${sweep_dir:${study},${budget.name}}`` places a study's sweep at
``runs/sweeps/<study>/<budget>`` — the same directory every time, so rerunning the command
finishes what is missing — and any other multirun at ``runs/multirun/<date>/<time>``.
"""

from __future__ import annotations

from datetime import datetime

from omegaconf import OmegaConf

THESIS_NOVELTY_K = {"maze": 0.8, "apartment": 1.8, "apartment2": 1.8}
DEFAULT_NOVELTY_K = 0.8


def novelty_k(floorplan: str) -> float:
    """The thesis's novelty distance ``k`` for ``floorplan`` (a name or a path)."""
    return THESIS_NOVELTY_K.get(str(floorplan), DEFAULT_NOVELTY_K)


_STARTED = datetime.now()


def sweep_dir(study: str | None, budget: str | None) -> str:
    """The multirun directory of a study (stable) or of an ad-hoc sweep (timestamped)."""
    if study:
        return f"runs/sweeps/{study}/{budget or 'custom'}"
    return f"runs/multirun/{_STARTED:%Y-%m-%d}/{_STARTED:%H-%M-%S}"


def sweep_subdir(study: str | None, num: int, override_dirname: str) -> str:
    """A study's job directory is named by its overrides (stable when the grid changes; a
    ``/`` in a value, as in a checkpoint's path, becomes ``_``); an ad-hoc sweep's by its job
    number."""
    return (override_dirname.replace("/", "_") or "default") if study else str(num)


def register_resolvers(schema: bool = True) -> None:
    """Register the resolvers above and, with ``schema``, the config schema
    (:mod:`mapexplore.config.schema`, which imports the agents and so torch); call before
    composing a config. ``import mapexplore`` registers the resolvers alone."""
    if schema:
        from mapexplore.config.schema import register

        register()
    OmegaConf.register_new_resolver("novelty_k", novelty_k, replace=True)
    OmegaConf.register_new_resolver("sweep_dir", sweep_dir, replace=True, use_cache=True)
    OmegaConf.register_new_resolver("sweep_subdir", sweep_subdir, replace=True)
