"""Build environments from configuration (the ``env`` and ``slam`` config groups)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any

from torchrl.envs import TransformedEnv

from mapexplore.envs.explore import ExploreEnv, SimParams
from mapexplore.envs.transforms import MappingTransform
from mapexplore.errors import ConfigError
from mapexplore.floorplan.model import FloorPlan
from mapexplore.floorplan.sources import PlanSource, open_source
from mapexplore.sensors.lidar import LidarParams
from mapexplore.sensors.odometry import OdometryParams
from mapexplore.sim.world import ControllerParams, RobotParams, WorldParams
from mapexplore.slam.mappers import GroundTruthMapper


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
    plan: FloorPlan | PlanSource | str | list[str],
    *,
    num_envs: int | None = None,
    sim: SimParams | None = None,
    mapper: Callable[..., object] = GroundTruthMapper,
    start: str | list[str] = "all",
    seed: int = 0,
    emit_map: bool = False,
    local_map_size: int = 0,
    local_map_stride: int = 1,
    device: str = "cpu",
) -> TransformedEnv:
    """The simulator with its mapping transform: raw sensors plus SLAM pose, completeness and
    entropy. Later transforms (features, rewards, episode rules) go on top. ``plan`` is
    anything ``env.floorplan`` may be (:func:`~mapexplore.floorplan.sources.open_source`)."""
    sim = sim or SimParams()
    source = open_source(plan, seed=seed, robot_radius=sim.robot.radius)
    base = ExploreEnv(source, num_envs=num_envs, sim=sim, start=start, seed=seed, device=device)
    mapping = MappingTransform(mapper, emit_map, local_map_size, local_map_stride)
    return TransformedEnv(base, mapping)


#: Observation parts (thesis eq. 4.10) and the key each writes.
OBSERVATION_PARTS = (
    "lidar",
    "pose",
    "prev_action",
    "completeness_remaining",
    "steps_remaining",
    "local_map",
)


def make_env(
    cfg: Mapping[str, Any], *, seed: int = 0, num_envs: int | None = None, emit_map: bool = False
) -> TransformedEnv:
    """The fully transformed env of ``cfg`` (keys ``env``, ``slam``, ``reward``, ``episode``,
    ``features``): simulator → mapping → episode rules → features → ``observation`` →
    reward → episode totals, the last four in one pass (:class:`EpisodeStep`). Training and
    evaluation use the same env; exploration noise lives in the policy.
    """
    from hydra.utils import instantiate
    from omegaconf import OmegaConf

    from mapexplore.envs import episode as E
    from mapexplore.envs.step import Chain, EpisodeStep

    env_cfg = OmegaConf.to_container(cfg["env"], resolve=True)
    ep, feat = cfg["episode"], cfg["features"]
    sim = make_sim_params(env_cfg)
    reward = _make_reward(cfg["reward"])
    env = make_base_env(
        env_cfg["floorplan"],
        num_envs=num_envs if num_envs is not None else env_cfg["num_envs"],
        sim=sim,
        mapper=instantiate(cfg["slam"]),
        start=env_cfg["start"],
        seed=seed,
        emit_map=emit_map,
        local_map_size=int(feat.local_map_size),
        local_map_stride=int(feat.local_map_stride),
    )
    rules = E.MapCompletion(float(ep.completeness_threshold), float(ep.l_min))
    features = _features(cfg, sim, env.base_env.source.bounds)
    metrics = E.EpisodeMetrics(list(reward.terms))
    mapping = env.transform
    mapping.reset_parent()
    env.transform = Chain(mapping)  # later transforms (an agent's) are appended to it
    env.append_transform(EpisodeStep(int(ep.max_steps), rules, features, reward, metrics))
    return env


def _make_reward(spec):
    """The ``reward`` group's :class:`~mapexplore.rewards.Reward`; a bad term is a
    :class:`ConfigError` naming the error Hydra wraps."""
    from hydra.errors import InstantiationException
    from hydra.utils import instantiate

    try:
        return instantiate(spec)
    except Exception as exc:
        cause = exc
        while isinstance(cause, InstantiationException) and cause.__cause__ is not None:
            cause = cause.__cause__
        raise ConfigError(f"reward: {cause}") from exc


def _features(cfg, sim: SimParams, bounds: tuple[float, float, float, float]):
    """The ``features.parts`` and their concatenation into ``observation``, in one transform."""
    from mapexplore.envs import features as F

    feat, ep = cfg["features"], cfg["episode"]
    parts = [str(p) for p in feat.parts]
    unknown = [p for p in parts if p not in OBSERVATION_PARTS]
    if unknown:
        raise ConfigError(
            f"features.parts: unknown part {unknown[0]!r}; allowed: {', '.join(OBSERVATION_PARTS)}"
        )
    threshold, max_steps = float(ep.completeness_threshold), int(ep.max_steps)
    makers = {
        "lidar": lambda: F.LidarDownsample(int(feat.lidar_beams), sim.lidar.max_range),
        "pose": lambda: F.PoseFeature(bounds),
        "prev_action": lambda: F.PreviousAction(sim.robot.action_low, sim.robot.action_high),
        "completeness_remaining": lambda: F.CompletenessRemaining(threshold),
        "steps_remaining": lambda: F.StepsRemaining(max_steps),
        "local_map": lambda: F.LocalMap(int(feat.local_map_size) // int(feat.local_map_stride)),
    }
    if "local_map" in parts and not int(feat.local_map_size):
        raise ConfigError("features.parts has local_map but features.local_map_size is 0")
    return F.Features([makers[p]() for p in parts])


def make_envs(cfg: Mapping[str, Any], *, seed: int = 0) -> tuple[TransformedEnv, TransformedEnv]:
    """A training env and a matching evaluation env: the same transforms and plan, an
    independent seed (``seed + 10_000``), one robot. Exploration noise belongs to the policy,
    so the evaluation env needs nothing switched off."""
    from omegaconf import OmegaConf

    train = make_env(cfg, seed=seed)
    single = OmegaConf.merge(cfg, {"env": {"num_envs": None}})
    return train, make_env(single, seed=seed + 10_000)


def find_transform(env: TransformedEnv, cls: type):
    """The first transform of type ``cls`` in ``env``, searching nested ``Compose`` and the
    ``components`` of a fused transform (:class:`~mapexplore.envs.step.EpisodeStep`)."""
    from torchrl.envs import Compose

    env = getattr(env, "control_env", env)  # a decision env: its control env's transforms
    stack = list(env.transform) if isinstance(env.transform, Compose) else [env.transform]
    while stack:
        t = stack.pop(0)
        if isinstance(t, cls):
            return t
        if isinstance(t, Compose):
            stack = list(t) + stack
        else:
            stack = list(getattr(t, "components", ())) + stack
    raise LookupError(f"no {cls.__name__} in the env's transforms")


def reward_terms(env) -> list[str]:
    """The names of the reward terms ``env`` pays (its ``reward_terms``, or its reward
    transform's): the ``reward_<term>`` columns of its ``episode`` tensor."""
    from mapexplore.rewards import Reward

    terms = getattr(env, "reward_terms", None)
    return list(terms) if terms else list(find_transform(env, Reward).terms)
