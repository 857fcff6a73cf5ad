"""State features (thesis eq. 4.10) and episode rules as small TorchRL transforms.

``s_t = [l_t (80 ranges), p_t (SLAM pose), a_{t-1}, C - c_t, T - t]``: each part is one
transform writing one normalised key; :func:`observation_transforms` concatenates the chosen
parts into ``observation``.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs.transforms import Transform

from mapexplore.envs.transforms import COMPLETENESS, N_EFF, SLAM_POSE
from mapexplore.floorplan.model import FloorPlan

LIDAR, POSE, PREV_ACTION, COMPLETENESS_LEFT, STEPS_LEFT = (
    "lidar",
    "pose",
    "prev_action",
    "completeness_remaining",
    "steps_remaining",
)


class _Feature(Transform):
    """A transform computing ``out_key`` from the next tensordict, at reset and step alike."""

    size = 1

    def __init__(self, out_key: str) -> None:
        super().__init__(in_keys=[], out_keys=[out_key])
        self.out_key = out_key

    def compute(self, td: TensorDictBase, prev: TensorDictBase | None) -> torch.Tensor:
        raise NotImplementedError

    def _reset(self, tensordict, tensordict_reset):
        tensordict_reset.set(self.out_key, self.compute(tensordict_reset, None))
        return tensordict_reset

    def _step(self, tensordict, next_tensordict):
        next_tensordict.set(self.out_key, self.compute(next_tensordict, tensordict))
        return next_tensordict

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        b = observation_spec.shape
        observation_spec[self.out_key] = Unbounded((*b, self.size), dtype=torch.float32)
        return observation_spec


class LidarDownsample(_Feature):
    """``num_beams`` evenly spaced beams of the full scan, divided by the max range (→ [0, 1]).

    Args:
        num_beams: Beams kept (thesis: 80 of 720).
        max_range: Range that maps to 1.
    """

    def __init__(self, num_beams: int = 80, max_range: float = 10.0, in_key: str = "scan") -> None:
        if num_beams < 1:
            raise ValueError(f"features.lidar.num_beams must be >= 1, got {num_beams}")
        super().__init__(LIDAR)
        self.num_beams, self.max_range, self.in_key = num_beams, max_range, in_key
        self.size = num_beams

    def compute(self, td, prev):
        scan = td.get(self.in_key)
        idx = torch.linspace(0, scan.shape[-1], self.num_beams + 1)[:-1].long()
        return scan[..., idx] / self.max_range


class PoseFeature(_Feature):
    """SLAM pose as ``[x, y]`` scaled to [-1, 1] over the plan's bounds and ``yaw / π``."""

    size = 3

    def __init__(self, plan: FloorPlan) -> None:
        super().__init__(POSE)
        xmin, ymin, xmax, ymax = plan.bounds
        self.centre = torch.tensor([(xmin + xmax) / 2, (ymin + ymax) / 2, 0.0])
        self.half = torch.tensor([(xmax - xmin) / 2, (ymax - ymin) / 2, math.pi])

    def compute(self, td, prev):
        return (td.get(SLAM_POSE) - self.centre) / self.half


class PreviousAction(_Feature):
    """The action that led to this state, scaled to [-1, 1] by the action bounds; 0 at reset."""

    size = 2

    def __init__(self, low: np.ndarray, high: np.ndarray) -> None:
        super().__init__(PREV_ACTION)
        self.low = torch.as_tensor(low, dtype=torch.float32)
        self.high = torch.as_tensor(high, dtype=torch.float32)

    def compute(self, td, prev):
        if prev is None:
            return torch.zeros((*td.batch_size, 2))
        a = prev.get("action")
        return 2 * (a - self.low) / (self.high - self.low) - 1


class CompletenessRemaining(_Feature):
    """``C - c_t``: how much of the map is still missing before success."""

    def __init__(self, threshold: float = 0.93) -> None:
        super().__init__(COMPLETENESS_LEFT)
        self.threshold = threshold

    def compute(self, td, prev):
        return self.threshold - td.get(COMPLETENESS)


class StepsRemaining(_Feature):
    """``(T - t) / T`` from TorchRL's ``step_count``."""

    def __init__(self, max_steps: int = 1000) -> None:
        super().__init__(STEPS_LEFT)
        self.max_steps = max_steps

    def compute(self, td, prev):
        t = td.get("step_count").to(torch.float32)
        return (self.max_steps - t) / self.max_steps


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
        b = td.batch_size
        n = max(int(np.prod(b)), 1)
        values = {
            k: torch.as_tensor(self._totals[:, j], dtype=torch.float32).reshape(*b, 1)
            for j, k in enumerate(self._columns())
        }
        values["map_completeness"] = td.get(COMPLETENESS).clone()
        values["success"] = td.get("success").clone()
        values["pose_error_m"] = values["pose_error_m"] / values["actions"].clamp(min=1.0)
        values["actions"] = values["actions"].reshape(n).to(torch.int64).reshape(*b, 1)
        values["n_eff_min"] = torch.as_tensor(self._n_eff, dtype=torch.float32).reshape(*b, 1)
        td.set("episode", td.empty().update(values))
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
