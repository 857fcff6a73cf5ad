"""Build environments from configuration (the ``env`` and ``slam`` config groups)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any

from torchrl.envs import TransformedEnv

from mapexplore.envs.explore import ExploreEnv, SimParams
from mapexplore.envs.transforms import MappingTransform
from mapexplore.floorplan.importers import load_floorplan
from mapexplore.floorplan.model import FloorPlan
from mapexplore.sensors.lidar import LidarParams
from mapexplore.sensors.odometry import OdometryParams
from mapexplore.sim.world import ControllerParams, RobotParams, WorldParams
from mapexplore.slam.mappers import GroundTruthMapper


class ConfigError(ValueError):
    """A configuration value is unusable; the message names the key and what is allowed."""


def build_dataclass(cls: type, values: Mapping[str, Any] | None, prefix: str) -> Any:
    """Instantiate ``cls`` from ``values``, naming the key on an unknown or bad entry."""
    values = dict(values or {})
    allowed = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(values) - set(allowed))
    if unknown:
        raise ConfigError(f"unknown key {prefix}.{unknown[0]}; allowed keys: {', '.join(allowed)}")
    try:
        return cls(**values)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"bad value in {prefix}: {exc}") from exc


def make_sim_params(cfg: Mapping[str, Any]) -> SimParams:
    """``SimParams`` from the ``env`` config's ``robot``, ``controller``, ``world``, ``lidar``
    and ``odometry`` blocks."""
    return SimParams(
        robot=build_dataclass(RobotParams, cfg.get("robot"), "env.robot"),
        controller=build_dataclass(ControllerParams, cfg.get("controller"), "env.controller"),
        world=build_dataclass(WorldParams, cfg.get("world"), "env.world"),
        lidar=build_dataclass(LidarParams, cfg.get("lidar"), "env.lidar"),
        odometry=build_dataclass(OdometryParams, cfg.get("odometry"), "env.odometry"),
    )


def make_base_env(
    plan: FloorPlan | str,
    *,
    num_envs: int | None = None,
    sim: SimParams | None = None,
    mapper: Callable[..., object] = GroundTruthMapper,
    start: str | list[str] = "all",
    seed: int = 0,
    emit_map: bool = False,
    device: str = "cpu",
) -> TransformedEnv:
    """The simulator with its mapping transform: raw sensors plus SLAM pose, completeness and
    entropy. Later transforms (features, rewards, episode rules) go on top."""
    sim = sim or SimParams()
    if isinstance(plan, str):
        plan = load_floorplan(plan, seed=seed, robot_radius=sim.robot.radius)
    base = ExploreEnv(plan, num_envs=num_envs, sim=sim, start=start, seed=seed, device=device)
    return TransformedEnv(base, MappingTransform(mapper, emit_map=emit_map))
