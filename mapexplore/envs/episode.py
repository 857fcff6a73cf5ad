"""Episode rules and metrics as TorchRL transforms: when an episode succeeds or crashes
(:class:`MapCompletion`) and the running totals every results table is built from
(:class:`EpisodeMetrics`)."""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs.transforms import Transform

from mapexplore.envs.transforms import COMPLETENESS, N_EFF, SLAM_POSE


class MapCompletion(Transform):
    """Episode rule: terminate (success) when ``c_t >= C``; flag ``crash`` when a range is
    within ``l_min``. Crashes are counted, not terminal (thesis §4.2)."""

    def __init__(self, threshold: float = 0.93, l_min: float = 0.2) -> None:
        if not 0 < threshold <= 1:
            raise ValueError(f"episode.completeness_threshold must be in (0, 1], got {threshold}")
        super().__init__(in_keys=[], out_keys=["crash", "success"])
        self.threshold, self.l_min = threshold, l_min

    def _flags(self, td: TensorDictBase) -> None:
        success = td.get(COMPLETENESS) >= self.threshold
        td.set("success", success)
        td.set("crash", td.get("scan").min(dim=-1, keepdim=True).values <= self.l_min + 1e-6)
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

    def _write(self, td: TensorDictBase) -> TensorDictBase:
        """One float32 block of the running totals, split into ``(*b, 1)`` views: one
        conversion and one tensordict per step."""
        b = td.batch_size
        columns = self._columns()
        block = torch.from_numpy(self._totals.astype(np.float32)).reshape(*b, len(columns))
        values = dict(zip(columns, block.split(1, dim=-1), strict=True))
        values["map_completeness"] = td.get(COMPLETENESS).clone()
        values["success"] = td.get("success").clone()
        values["pose_error_m"] = values["pose_error_m"] / values["actions"].clamp(min=1.0)
        values["actions"] = values["actions"].to(torch.int64)
        values["n_eff_min"] = torch.from_numpy(self._n_eff.astype(np.float32)).reshape(*b, 1)
        td.set("episode", TensorDict(values, batch_size=b, device=td.device))
        return td

    def _reset(self, tensordict, tensordict_reset):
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
        return self._write(tensordict_reset)

    def _step(self, tensordict, next_tensordict):
        n = len(self._totals)
        get = lambda td, k: td.get(k).detach().cpu().numpy().reshape(n, -1)  # noqa: E731
        step = np.zeros_like(self._totals)
        step[:, 0] = get(next_tensordict, "reward")[:, 0]
        step[:, 1] = get(next_tensordict, "crash")[:, 0]
        moved = get(next_tensordict, "true_pose")[:, :2] - get(tensordict, "true_pose")[:, :2]
        step[:, 2] = np.hypot(moved[:, 0], moved[:, 1])
        step[:, 3] = 1.0
        err = get(next_tensordict, SLAM_POSE)[:, :2] - get(next_tensordict, "true_pose")[:, :2]
        step[:, 4] = np.hypot(err[:, 0], err[:, 1])
        for j, t in enumerate(self.term_names):
            step[:, 5 + j] = get(next_tensordict, ("reward_terms", t))[:, 0]
        self._totals += step
        self._n_eff = np.minimum(self._n_eff, get(next_tensordict, N_EFF)[:, 0])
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
