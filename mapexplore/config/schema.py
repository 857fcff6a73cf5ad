"""The config schema: dataclasses registered in Hydra's ConfigStore.

Each parameter has one home: its field here (or in the parameter dataclass of the module
that uses it — ``RobotParams``, ``DDPGParams``, ``FrontierParams``, ...), with its type, its
default and its allowed range. The YAML files under ``conf/`` only choose and override.
Types are checked by OmegaConf as the config is composed; ranges and choices by
:func:`validate`, before a job starts, so that a bad value is one line naming the key, the
value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, ListConfig, OmegaConf

from mapexplore.agents.ddpg import DDPGParams
from mapexplore.agents.dqn import DQNParams
from mapexplore.agents.drqn import DRQNParams
from mapexplore.agents.frontier import FrontierParams
from mapexplore.agents.goal_dqn import GoalDQNParams
from mapexplore.agents.tour import TourParams
from mapexplore.errors import ConfigError
from mapexplore.rollout import WallFollowerParams
from mapexplore.sensors.lidar import LidarParams
from mapexplore.sensors.odometry import OdometryParams
from mapexplore.sim.world import ControllerParams, RobotParams, WorldParams

Check = Callable[[Any], str | None]


def at_least(low: float) -> Check:
    return lambda v: None if v is None or v >= low else f"must be at least {low}"


def in_range(low: float, high: float, low_open: bool = False) -> Check:
    def check(v):
        ok = v is None or (((low < v) if low_open else (low <= v)) and v <= high)
        return None if ok else f"must be in {'(' if low_open else '['}{low}, {high}]"

    return check


def one_of(*choices: str) -> Check:
    return lambda v: None if v in choices else f"must be one of {', '.join(choices)}"


def finite(v) -> str | None:
    return None if v is None or math.isfinite(v) else "must be a finite number"


def ranged(default: Any, check: Check, doc: str = "") -> Any:
    """A field with a default, a check of its value and a docstring."""
    return field(default=default, metadata={"check": check, "doc": doc})


_TYPES = {
    "int": int,
    "float": float,
    "bool": bool,
    "str": str,
    "float | None": Optional[float],
    "int | None": Optional[int],
}


def schema_of(params: type, **extra: Any) -> type:
    """A schema node of a (frozen) parameter dataclass: its fields with their types and
    defaults, which stay their one home, plus ``extra`` string fields."""
    fields = [
        (f.name, _TYPES.get(f.type, f.type), field(default=f.default))
        for f in dataclasses.fields(params)
    ]
    fields += [(k, str, field(default=v)) for k, v in extra.items()]
    return dataclasses.make_dataclass(f"{params.__name__}Schema", fields)


def algo_schema(params: type, name: str) -> type:
    """The ``algo`` schema of an agent: its parameters plus ``name``, which picks it."""
    return schema_of(params, name=name)


RobotSchema = schema_of(RobotParams)
ControllerSchema = schema_of(ControllerParams)
WorldSchema = schema_of(WorldParams)
LidarSchema = schema_of(LidarParams)
OdometrySchema = schema_of(OdometryParams)


@dataclass
class BudgetConfig:
    """How long a run trains and tests (``conf/budget/*.yaml`` choose the values)."""

    name: str = MISSING
    frames: int = ranged(MISSING, at_least(1), "training frames (robot steps) of a run")
    init_random_frames: int = ranged(MISSING, at_least(0), "frames before the first update")
    frames_per_batch: int = ranged(MISSING, at_least(1), "frames per collector batch")
    updates_per_batch: int = ranged(MISSING, at_least(0), "gradient steps per batch")
    max_steps: int = ranged(MISSING, at_least(1), "episode length T")
    eval_every: int = ranged(MISSING, at_least(1), "frames between periodic tests")
    eval_episodes_periodic: int = ranged(MISSING, at_least(0), "episodes per periodic test")
    eval_episodes: int = ranged(MISSING, at_least(1), "episodes of the final test")
    exploration_frames: int = ranged(100_000, at_least(1), "DQN/DRQN epsilon annealing")
    stop_after_successes: Optional[int] = ranged(
        None, at_least(1), "stop once this many training episodes in a row reach C"
    )


@dataclass
class EnvConfig:
    """The simulated robot, its sensors and the floor plan."""

    floorplan: Any = "maze"  # a plan, or a list, directory, glob or gen:FAMILY/SPLIT source
    start: Any = "first"
    num_envs: Optional[int] = ranged(None, at_least(1), "robots of a batched env")
    robot: RobotSchema = field(default_factory=RobotSchema)
    controller: ControllerSchema = field(default_factory=ControllerSchema)
    world: WorldSchema = field(default_factory=WorldSchema)
    lidar: LidarSchema = field(default_factory=LidarSchema)
    odometry: OdometrySchema = field(default_factory=OdometrySchema)


@dataclass
class TrainConfig:
    num_envs: int = ranged(4, at_least(1), "robots per collector step")
    #: the plans of the periodic tests (null: env.floorplan), e.g. gen:rooms/val, each from
    #: its first start; drawn with the same seed at every test, so each covers the same plans
    val_floorplan: Optional[str] = None
    #: single (this process), multi (TorchRL's MultiSyncCollector: train.workers processes)
    #: or ray (TorchRL's RayCollector: train.workers Ray actors; pip install mapexplore[ray])
    collector: str = ranged("single", one_of("single", "multi", "ray"))
    workers: int = ranged(2, at_least(1), "collector processes (train.collector=multi, ray)")
    #: ray.init keywords for train.collector=ray (e.g. address: auto for a running cluster)
    ray_init: Any = None
    #: what makes a periodic test the best yet, kept as best.pt: its mean completeness, or
    #: (path) the most episodes at C, then the shortest mean path of those
    best_by: str = ranged("completeness", one_of("completeness", "path"))


@dataclass
class EvalConfig:
    starts: Any = None
    repeats: Optional[int] = ranged(None, at_least(1), "episodes per start")
    gif: str = ranged("best", one_of("none", "best", "all"))
    plans: list[str] = field(default_factory=list)
    #: also the plans 0 .. generated_count - 1 of a generated family's split
    generated_family: Optional[str] = ranged(None, lambda v: None if v is None else
                                             one_of("rooms", "dungeon")(v))  # fmt: skip
    generated_split: str = ranged("test", one_of("train", "val", "test"))
    generated_count: int = ranged(100, at_least(1), "generated plans tested")
    #: T of each test episode as steps per m² of the plan's free area (null: episode.max_steps)
    steps_per_m2: Optional[float] = ranged(None, in_range(0.0, 1000.0, low_open=True))


@dataclass
class EpisodeConfig:
    max_steps: int = ranged("${budget.max_steps}", at_least(1), "T: truncation")
    completeness_threshold: float = ranged(0.93, in_range(0.0, 1.0, low_open=True), "C")
    l_min: float = ranged(0.2, at_least(0.0), "crash threshold on the nearest range (m)")


@dataclass
class FeaturesConfig:
    parts: list[str] = field(
        default_factory=lambda: [
            "lidar", "pose", "prev_action", "completeness_remaining", "steps_remaining"
        ]
    )  # fmt: skip
    lidar_beams: int = ranged(80, at_least(1), "beams of the downsampled scan")
    local_map_size: int = ranged(0, at_least(0), "cells of a local map crop (0: none)")
    local_map_stride: int = ranged(2, at_least(1), "cells per crop cell")


@dataclass
class RolloutConfig:
    steps: int = ranged(300, at_least(1), "control steps of 0.2 s")
    gif: bool = True
    frame_every: int = ranged(2, at_least(1), "keep every k-th frame in the GIF")
    scale: float = ranged(40.0, in_range(0.0, 1000.0, low_open=True), "pixels per metre")


@dataclass
class Config:
    """The whole job config (``conf/config.yaml`` chooses the groups)."""

    mode: str = ranged("train", one_of("train", "eval", "rollout"))
    study: Optional[str] = None
    dry_run: bool = False
    threads: Optional[int] = ranged(None, at_least(1), "torch threads per job")
    checkpoint: Optional[str] = None
    resume: bool = False
    reuse_training: Optional[str] = None
    seed: int = ranged(0, at_least(0), "the run's seed")
    device: str = ranged("auto", one_of("auto", "cpu", "cuda"))
    env: EnvConfig = field(default_factory=EnvConfig)
    budget: BudgetConfig = field(default_factory=BudgetConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    episode: EpisodeConfig = field(default_factory=EpisodeConfig)
    features: FeaturesConfig = field(default_factory=FeaturesConfig)
    rollout: RolloutConfig = field(default_factory=RolloutConfig)
    algo: Any = MISSING
    slam: Any = MISSING
    reward: Any = MISSING
    logger: Any = MISSING


ALGO_SCHEMAS = {
    name: algo_schema(params, name)
    for name, params in (
        ("ddpg", DDPGParams),
        ("dqn", DQNParams),
        ("drqn", DRQNParams),
        ("goal_dqn", GoalDQNParams),
        ("frontier", FrontierParams),
        ("wall_follower", WallFollowerParams),
        ("completion_tour", TourParams),
    )
}


def register() -> None:
    """Register the schema in Hydra's ConfigStore (``conf/config.yaml`` and ``conf/algo/*``
    name them in their defaults lists)."""
    cs = ConfigStore.instance()
    cs.store(name="config_schema", node=Config)
    for name, node in ALGO_SCHEMAS.items():
        cs.store(group="algo", name=f"{name}_schema", node=node)


def _checks(node: DictConfig, prefix: str):
    kind = OmegaConf.get_type(node)
    if dataclasses.is_dataclass(kind):
        for f in dataclasses.fields(kind):
            check = f.metadata.get("check")
            value = node.get(f.name)
            if check is None or isinstance(value, (DictConfig, ListConfig)):
                continue
            problem = check(value)
            if problem is None and isinstance(value, float):
                problem = finite(value)
            if problem:
                yield f"{prefix}{f.name}={value!r}: {problem}"
    for key in node:
        child = node._get_node(key)
        if isinstance(child, DictConfig):
            yield from _checks(child, f"{prefix}{key}.")


def validate(cfg: DictConfig) -> None:
    """Check every ranged field of ``cfg``; the first problem is a :class:`ConfigError`."""
    from omegaconf.errors import OmegaConfBaseException

    try:
        problems = list(_checks(cfg, ""))
    except OmegaConfBaseException as exc:
        raise ConfigError(f"the config does not resolve: {str(exc).splitlines()[0]}") from exc
    if problems:
        raise ConfigError(problems[0])


def declared_keys() -> set[str]:
    """The dotted keys of the top-level schema (``budget.frames``, ``env.robot.radius``, ...)."""
    from mapexplore.run.identity import flatten

    return set(flatten(OmegaConf.to_container(OmegaConf.structured(Config))))
