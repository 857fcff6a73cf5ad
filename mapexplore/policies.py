"""Policy sources: what a test runs. Each builds, for a config of any plan, the evaluation
env and the policy to run in it (:class:`~mapexplore.protocols.PolicySource`)."""

from __future__ import annotations

from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf

from mapexplore.errors import CheckpointError, ConfigError


def pick_device(name: str) -> torch.device:
    """``auto`` (CUDA if there is one), ``cpu`` or ``cuda``."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ConfigError("device=cuda but no CUDA device is available; use device=auto or cpu")
    return torch.device(name)


def check_checkpoint(state: dict, algo: str, obs_dim: int, path: Path) -> None:
    """Refuse a checkpoint of another algorithm or observation layout, with a message."""
    if state.get("algo") != algo:
        raise CheckpointError(
            f"{path} is a {state.get('algo')!r} checkpoint; this run's algorithm is {algo!r}"
        )
    if state.get("obs_dim") != obs_dim:
        raise CheckpointError(
            f"{path} was saved with a {state.get('obs_dim')}-dimensional observation; this "
            f"run's is {obs_dim}-dimensional (features.parts / lidar_beams differ)"
        )


def agent_classes(algo: dict, where: str):
    """``(agent class, params)`` for an ``algo`` config block (its ``name`` picks the agent)."""
    from mapexplore.agents import AGENTS
    from mapexplore.envs.factory import build_dataclass

    algo = dict(algo)
    name = algo.pop("name", None)
    if name not in AGENTS:
        raise ConfigError(f"{where}: unknown agent {name!r}; known agents: {', '.join(AGENTS)}")
    agent_cls, params_cls = AGENTS[name]
    return name, agent_cls, build_dataclass(params_cls, algo, "algo")


class AgentSource:
    """A trained agent's noise-free policy, for envs of any plan with its observation layout."""

    def __init__(self, agent_cls, params, agent, obs_dim: int, source: Path | str) -> None:
        self.agent_cls, self.params, self.agent = agent_cls, params, agent
        self.obs_dim, self.source = obs_dim, source

    def make(self, cfg: DictConfig, seed: int):
        from torchrl.envs import InitTracker

        from mapexplore.envs.factory import make_env

        if hasattr(self.agent_cls, "test_env"):  # its own control-level policy
            return self.agent_cls.test_env(cfg, self.params, self.agent, seed)
        else:
            env = self.agent_cls.prepare_env(make_env(cfg, seed=seed, emit_map=True), self.params)
            env.append_transform(InitTracker())  # recurrent policies read is_init
        obs_dim = env.observation_spec["observation"].shape[-1]
        if obs_dim != self.obs_dim:
            raise CheckpointError(
                f"{self.source} was saved with a {self.obs_dim}-dimensional observation; on "
                f"{cfg.env.floorplan} this config gives {obs_dim} (features.parts / "
                "lidar_beams differ)"
            )
        return env, self.agent.eval_policy


class FrontierSource:
    """The frontier explorer of ``conf/algo/frontier.yaml``, built for each env's plan."""

    def make(self, cfg: DictConfig, seed: int):
        from mapexplore.agents.frontier import FrontierExplorer, FrontierParams
        from mapexplore.envs.factory import build_dataclass, make_env, make_sim_params

        env = make_env(cfg, seed=seed, emit_map=True)
        params = OmegaConf.to_container(cfg.algo, resolve=True)
        params.pop("name", None)
        robot = make_sim_params(OmegaConf.to_container(cfg.env, resolve=True)).robot
        explorer = FrontierExplorer(
            env.base_env.plan.grid,
            robot.radius,
            robot.max_linear,
            robot.max_angular,
            build_dataclass(FrontierParams, params, "algo"),
        )
        return env, explorer


class WallFollowerSource:
    """The scripted wall-avoiding explorer (:class:`~mapexplore.rollout.WallAvoider`)."""

    def make(self, cfg: DictConfig, seed: int):
        from mapexplore.envs.factory import make_env, make_sim_params
        from mapexplore.rollout import ScriptedPolicy, WallAvoider

        env = make_env(cfg, seed=seed, emit_map=True)
        robot = make_sim_params(OmegaConf.to_container(cfg.env, resolve=True)).robot
        avoider = WallAvoider(robot.max_linear, robot.max_angular, float(cfg.algo.clearance),
                              seed=seed)  # fmt: skip
        return env, ScriptedPolicy(avoider)


class TourSource:
    """The tour explorer of ``conf/algo/completion_tour.yaml`` over its map completion
    (``algo.completion``, loaded once), built for each env's plan."""

    def __init__(self) -> None:
        self.predictor, self.loaded = None, None

    def make(self, cfg: DictConfig, seed: int):
        from mapexplore.agents.completion import Completion, Optimistic
        from mapexplore.agents.tour import TourExplorer, TourParams
        from mapexplore.envs.factory import build_dataclass, make_env, make_sim_params

        params = OmegaConf.to_container(cfg.algo, resolve=True)
        params.pop("name", None)
        params = build_dataclass(TourParams, params, "algo")
        key = (params.completion, params.wall_weight)
        if self.loaded != key:  # a file's network, loaded once for all plans
            self.predictor = (Completion(params.completion, params.wall_weight)
                              if params.completion else Optimistic())  # fmt: skip
            self.loaded = key
        env = make_env(cfg, seed=seed, emit_map=True)
        sim = make_sim_params(OmegaConf.to_container(cfg.env, resolve=True))
        explorer = TourExplorer(env.base_env.plan.grid, sim.robot.radius, sim.robot.max_linear,
                                sim.robot.max_angular, params, self.predictor,
                                sim.lidar.max_range)  # fmt: skip
        return env, explorer


#: The explorers that need no checkpoint, by ``algo.name``.
SCRIPTED = {
    "frontier": FrontierSource,
    "wall_follower": WallFollowerSource,
    "completion_tour": TourSource,
}


def with_checkpoint_features(cfg: DictConfig) -> DictConfig:
    """``cfg`` with the ``features`` its checkpoint was trained on.

    A trained agent reads only the observation it learned on (its parts, beams and map
    crop), so ``mode=eval`` takes that layout from the checkpoint rather than from the run's
    config, as it takes the agent from it, and logs when the two differ. A scripted
    explorer, or a missing checkpoint (refused by :func:`load_source`), keeps ``cfg``.
    """
    import logging

    from mapexplore.run.recorder import RunDir

    if cfg.algo.name in SCRIPTED or not cfg.checkpoint:
        return cfg
    path = Path(str(cfg.checkpoint)).expanduser()
    if not path.is_file():
        return cfg
    trained = (RunDir(path.parent).load_checkpoint(path).get("config") or {}).get("features")
    if not trained:
        return cfg
    if OmegaConf.to_container(cfg.features, resolve=True) != trained:
        logging.getLogger("mapexplore.eval").info(
            "features of the checkpoint, which reads only the observation it learned on: %s",
            trained,
        )
    return OmegaConf.merge(cfg, {"features": trained})


def load_source(cfg: DictConfig, asked_algo: str | None = None):
    """The policy source ``mode=eval`` tests, a description and its training frames.

    ``asked_algo`` is an ``algo=`` given on the command line: a checkpoint of another agent
    is then refused rather than evaluated as what it is.
    """
    from mapexplore.envs.factory import make_env
    from mapexplore.run.recorder import RunDir

    if cfg.algo.name in SCRIPTED:
        return SCRIPTED[cfg.algo.name](), {"algo": str(cfg.algo.name)}, 0
    path = cfg.checkpoint
    if not path:
        raise ConfigError(
            "mode=eval needs checkpoint=PATH (a latest.pt or best.pt of a run), "
            "or algo=frontier (or nearest_frontier, wall_follower, completion_tour) for an "
            "explorer that needs none"
        )
    path = Path(str(path)).expanduser()
    if not path.is_file():
        raise ConfigError(f"checkpoint={path}: no such file")
    state = RunDir(path.parent).load_checkpoint(path)
    name, agent_cls, params = agent_classes(state["config"]["algo"], str(path))
    if asked_algo is not None and asked_algo != name:
        raise ConfigError(
            f"checkpoint={path} is a {name!r} agent but algo={asked_algo} was given; drop "
            f"algo= (the checkpoint says which agent it is) or give algo={name}"
        )
    single = OmegaConf.merge(cfg, {"env": {"num_envs": None}})
    if hasattr(agent_cls, "build_env"):
        probe = agent_cls.build_env(single, params, 0, None, False)
    else:
        probe = agent_cls.prepare_env(make_env(single, seed=0), params)
    obs_dim = probe.observation_spec["observation"].shape[-1]
    check_checkpoint(state, name, obs_dim, path)
    agent = agent_cls(obs_dim, probe.action_spec, params, pick_device("cpu"))
    agent.load_state_dict(state["agent"])
    source = AgentSource(agent_cls, params, agent, obs_dim, path)
    return source, {"algo": name, "checkpoint": str(path)}, int(state.get("frames", 0))
