"""Episode rules and metrics as TorchRL transforms: when an episode succeeds or crashes
(:class:`MapCompletion`) and the running totals every results table is built from
(:class:`EpisodeMetrics`)."""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs.transforms import Transform

from mapexplore.envs.arrays import StepArrays, as_tensor
from mapexplore.envs.transforms import COMPLETENESS, N_EFF, SLAM_POSE
from mapexplore.rewards.transform import TERMS_KEY


class MapCompletion(Transform):
    """Episode rule: terminate (success) when ``c_t >= C``; flag ``crash`` when a range is
    within ``l_min``. Crashes are counted, not terminal (thesis §4.2)."""

    def __init__(self, threshold: float = 0.93, l_min: float = 0.2) -> None:
        if not 0 < threshold <= 1:
            raise ValueError(f"episode.completeness_threshold must be in (0, 1], got {threshold}")
        super().__init__(in_keys=[], out_keys=["crash", "success"])
        self.threshold, self.l_min = threshold, l_min

    def flags(self, td: StepArrays) -> tuple[np.ndarray, np.ndarray]:
        """``success`` and ``crash`` of the state ``td``, bool ``(n, 1)``."""
        success = td.numpy(COMPLETENESS) >= np.float32(self.threshold)
        crash = td.numpy("scan").min(axis=-1, keepdims=True) <= np.float32(self.l_min + 1e-6)
        return success, crash

    def _flags(self, td: TensorDictBase) -> torch.Tensor:
        n = max(int(np.prod(td.batch_size)), 1)
        success, crash = (
            as_tensor(f, td.batch_size, td.device) for f in self.flags(StepArrays(td, n))
        )
        td.set("success", success)
        td.set("crash", crash)
        return success

    def _reset(self, tensordict, tensordict_reset):
        self._flags(tensordict_reset)
        return tensordict_reset

    def _step(self, tensordict, next_tensordict):
        success = self._flags(next_tensordict)
        term = next_tensordict.get("terminated") | success
        next_tensordict.set("terminated", term)
        done = next_tensordict.get("done") | term
        if "truncated" in next_tensordict.keys():
            done = done | next_tensordict.get("truncated")
        next_tensordict.set("done", done)
        return next_tensordict

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        b = observation_spec.shape
        for key in ("crash", "success"):
            observation_spec[key] = Bounded(0, 1, (*b, 1), dtype=torch.bool)
        return observation_spec


class EpisodeMetrics(Transform):
    """Running episode totals under ``episode``: the columns every thesis table is built from.

    Read them on the step where ``done`` is set: ``map_completeness`` (final), ``success``,
    ``reward`` and ``reward_<term>`` (sums of what each term paid), ``crash_steps``,
    ``trajectory_length_m`` (true pose), ``actions`` and ``pose_error_m`` (mean distance
    between the SLAM pose estimate and the true pose over the episode's steps; 0 with the
    ground-truth mapper) and ``n_eff_min`` (the smallest effective sample size of a particle
    filter over the episode; 1 for the single-hypothesis mappers). They restart at every
    reset.

    Args:
        term_names: Names of the reward terms (``Reward.terms``).
    """

    FIELDS = (
        "map_completeness",
        "success",
        "reward",
        "crash_steps",
        "trajectory_length_m",
        "actions",
    )

    def __init__(self, term_names: list[str]) -> None:
        super().__init__(in_keys=[], out_keys=["episode"])
        self.term_names = list(term_names)
        self._totals: np.ndarray | None = None
        self._n_eff: np.ndarray | None = (
            None  # (n,) running minimum  # (n, 4 + terms): reward, crash, length, actions
        )

    def _columns(self) -> list[str]:
        return [
            "reward",
            "crash_steps",
            "trajectory_length_m",
            "actions",
            "pose_error_m",  # a sum here; written as the mean over the episode's actions
            *(f"reward_{t}" for t in self.term_names),
        ]

    def totals(self, b, completeness: np.ndarray, success: np.ndarray, device=None):
        """The ``episode`` tensordict of the running totals, the step's completeness and
        success (``(n, 1)`` arrays); its values are ``(*b, 1)`` tensors."""
        block = self._totals.astype(np.float32)
        values = {k: block[:, j : j + 1] for j, k in enumerate(self._columns())}
        values["map_completeness"] = completeness.copy()
        values["success"] = success.copy()
        actions = values["actions"]
        values["pose_error_m"] = values["pose_error_m"] / np.maximum(actions, np.float32(1.0))
        values["actions"] = actions.astype(np.int64)
        values["n_eff_min"] = self._n_eff.astype(np.float32).reshape(-1, 1)
        tensors = {k: as_tensor(v, b, device) for k, v in values.items()}
        return TensorDict(tensors, batch_size=b, device=device)

    def _write(self, td: TensorDictBase) -> TensorDictBase:
        n = max(int(np.prod(td.batch_size)), 1)
        state = StepArrays(td, n)
        totals = self.totals(
            td.batch_size, state.numpy(COMPLETENESS), state.numpy("success"), td.device
        )
        td.set("episode", totals)
        return td

    def restart(self, tensordict: TensorDictBase | None, tensordict_reset: TensorDictBase) -> None:
        """Zero the totals of the robots being reset (all of them without ``_reset``)."""
        n = max(int(np.prod(tensordict_reset.batch_size)), 1)
        if self._totals is None or len(self._totals) != n:
            self._totals = np.zeros((n, len(self._columns())))
        idx = np.arange(n)
        if tensordict is not None and "_reset" in tensordict.keys():
            idx = np.nonzero(tensordict.get("_reset").reshape(n).cpu().numpy())[0]
        self._totals[idx] = 0.0
        if self._n_eff is None or len(self._n_eff) != n:
            self._n_eff = np.ones(n)
        self._n_eff[idx] = tensordict_reset.get(N_EFF).cpu().numpy().reshape(n)[idx]

    def add(self, prev: StepArrays, nxt: StepArrays) -> None:
        """Add one step (its ``reward``, ``crash``, motion, pose error and term shares)."""
        n = len(self._totals)
        step = np.zeros_like(self._totals)
        step[:, 0] = nxt.numpy("reward")[:, 0]
        step[:, 1] = nxt.numpy("crash")[:, 0]
        moved = nxt.numpy("true_pose")[:, :2] - prev.numpy("true_pose")[:, :2]
        step[:, 2] = np.hypot(moved[:, 0], moved[:, 1])
        step[:, 3] = 1.0
        err = nxt.numpy(SLAM_POSE)[:, :2] - nxt.numpy("true_pose")[:, :2]
        step[:, 4] = np.hypot(err[:, 0], err[:, 1])
        for j, t in enumerate(self.term_names):
            step[:, 5 + j] = nxt.numpy((TERMS_KEY, t))[:, 0]
        self._totals += step
        self._n_eff = np.minimum(self._n_eff, nxt.numpy(N_EFF)[:, 0].reshape(n))

    def _reset(self, tensordict, tensordict_reset):
        self.restart(tensordict, tensordict_reset)
        return self._write(tensordict_reset)

    def _step(self, tensordict, next_tensordict):
        n = max(int(np.prod(next_tensordict.batch_size)), 1)
        self.add(StepArrays(tensordict, n), StepArrays(next_tensordict, n))
        return self._write(next_tensordict)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        b = observation_spec.shape
        spec = {k: Unbounded((*b, 1), dtype=torch.float32) for k in self._columns()}
        spec["actions"] = Unbounded((*b, 1), dtype=torch.int64)
        spec["n_eff_min"] = Unbounded((*b, 1), dtype=torch.float32)
        spec["map_completeness"] = Bounded(0.0, 1.0, (*b, 1), dtype=torch.float32)
        spec["success"] = Bounded(0, 1, (*b, 1), dtype=torch.bool)
        observation_spec["episode"] = Composite(spec, shape=b)
        return observation_spec
