"""The interfaces the run core relies on, declared (``typing.Protocol``) rather than found
with ``hasattr``: agents, mappers and policy sources."""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import torch
from tensordict import TensorDictBase


@runtime_checkable
class Agent(Protocol):
    """A learning agent (:mod:`mapexplore.agents`): DDPG, DQN, DRQN.

    ``explore`` is the collecting policy (with noise), ``eval_policy`` the noise-free one
    that tests use; ``update`` takes one gradient step on a sampled batch and returns its
    losses (raising ``FloatingPointError`` on a non-finite loss, before changing weights).

    An agent with an env of its own (``goal_dqn``: goal decisions) also has two static
    methods: ``build_env(cfg, params, seed, num_envs, emit_map)``, the env it trains in, in
    place of ``prepare_env``; and ``test_env(cfg, params, agent, seed)``, the env and policy
    its tests run.
    """

    explore: Any
    eval_policy: Any

    @staticmethod
    def prepare_env(env, params) -> Any: ...

    def make_buffer(self, size: int, device: torch.device) -> Any: ...

    def noise_step(self, frames: int) -> None: ...

    def update(self, batch: TensorDictBase) -> dict[str, float]: ...

    def state_dict(self) -> dict: ...

    def load_state_dict(self, state: dict) -> None: ...


@runtime_checkable
class Mapper(Protocol):
    """A SLAM back end behind :class:`~mapexplore.envs.transforms.MappingTransform`:
    ground truth, odometry or the particle filter (:mod:`mapexplore.slam`)."""

    def reset(self, idx, scans, odom_poses, true_poses) -> None: ...

    def update(self, scans, odom_poses, true_poses) -> None: ...

    def completeness(self) -> Any: ...

    def entropy(self) -> Any: ...

    def ternary(self, i: int) -> Any: ...

    def n_eff(self) -> Any: ...


@runtime_checkable
class PolicySource(Protocol):
    """Builds, for a config of any plan, the evaluation env and the policy to run in it
    (:mod:`mapexplore.policies`)."""

    def make(self, cfg, seed: int) -> tuple[Any, Any]: ...


@runtime_checkable
class StoppingPolicy(Protocol):
    """A scripted policy that can give up (the frontier explorer): ``finished`` says so."""

    finished: bool

    def reset(self) -> None: ...

    def __call__(self, td: TensorDictBase) -> TensorDictBase: ...
