"""State features (thesis eq. 4.10) as small TorchRL transforms.

``s_t = [l_t (80 ranges), p_t (SLAM pose), a_{t-1}, C - c_t, T - t]``: each part is one
transform writing one normalised key; :func:`~mapexplore.envs.factory.make_env` concatenates
the parts of ``features.parts`` into ``observation``. The episode rules and metrics are in
:mod:`mapexplore.envs.episode`.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs.transforms import Transform

from mapexplore.envs.arrays import StepArrays, as_tensor, batch_n
from mapexplore.envs.kernels import observe
from mapexplore.envs.transforms import COMPLETENESS, SLAM_POSE
from mapexplore.floorplan.model import FloorPlan

LIDAR, POSE, PREV_ACTION, COMPLETENESS_LEFT, STEPS_LEFT = (
    "lidar",
    "pose",
    "prev_action",
    "completeness_remaining",
    "steps_remaining",
)


class _Feature(Transform):
    """A transform computing ``out_key`` from the next tensordict, at reset and step alike.

    :meth:`compute` reads a :class:`~mapexplore.envs.arrays.StepArrays` of the state (and of
    the previous one on a step, ``None`` at reset) and returns a float32 ``(n, size)`` array.
    """

    size = 1

    def __init__(self, out_key: str) -> None:
        super().__init__(in_keys=[], out_keys=[out_key])
        self.out_key = out_key

    def compute(self, td: StepArrays, prev: StepArrays | None) -> np.ndarray:
        raise NotImplementedError

    def _write(self, td: TensorDictBase, prev: TensorDictBase | None) -> TensorDictBase:
        n = batch_n(td.batch_size)
        state = StepArrays(td, n)
        value = self.compute(state, None if prev is None else StepArrays(prev, n))
        td.set(self.out_key, as_tensor(value, td.batch_size, td.device))
        return td

    def _reset(self, tensordict, tensordict_reset):
        return self._write(tensordict_reset, None)

    def _step(self, tensordict, next_tensordict):
        return self._write(next_tensordict, tensordict)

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
        self._idx: np.ndarray | None = None

    def beams(self, width: int) -> np.ndarray:
        """The indices of the kept beams in a scan of ``width`` ranges."""
        if self._idx is None or self._width != width:
            self._width = width
            self._idx = np.linspace(0, width, self.num_beams + 1)[:-1].astype(np.int64)
        return self._idx

    def compute(self, td, prev):
        scan = td.numpy(self.in_key)
        return scan[:, self.beams(scan.shape[-1])] / np.float32(self.max_range)


class PoseFeature(_Feature):
    """SLAM pose as ``[x, y]`` scaled to [-1, 1] over the plan's bounds and ``yaw / π``.

    ``bounds`` ``(xmin, ymin, xmax, ymax)`` are the plan's, or, for robots with their own
    plans, the union of the source's (:attr:`PlanSource.bounds`)."""

    size = 3

    def __init__(self, bounds: tuple[float, float, float, float] | FloorPlan) -> None:
        super().__init__(POSE)
        xmin, ymin, xmax, ymax = bounds.bounds if isinstance(bounds, FloorPlan) else bounds
        self.centre = np.array([(xmin + xmax) / 2, (ymin + ymax) / 2, 0.0], np.float32)
        self.half = np.array([(xmax - xmin) / 2, (ymax - ymin) / 2, math.pi], np.float32)

    def compute(self, td, prev):
        return (td.numpy(SLAM_POSE) - self.centre) / self.half


class PreviousAction(_Feature):
    """The action that led to this state, scaled to [-1, 1] by the action bounds; 0 at reset."""

    size = 2

    def __init__(self, low: np.ndarray, high: np.ndarray) -> None:
        super().__init__(PREV_ACTION)
        self.low = np.asarray(low, dtype=np.float32)
        self.high = np.asarray(high, dtype=np.float32)

    def compute(self, td, prev):
        if prev is None:
            return np.zeros((td.n, 2), np.float32)
        a = prev.numpy("action")
        return 2 * (a - self.low) / (self.high - self.low) - 1


class CompletenessRemaining(_Feature):
    """``C - c_t``: how much of the map is still missing before success."""

    def __init__(self, threshold: float = 0.93) -> None:
        super().__init__(COMPLETENESS_LEFT)
        self.threshold = threshold

    def compute(self, td, prev):
        return self.threshold - td.numpy(COMPLETENESS)


class StepsRemaining(_Feature):
    """``(T - t) / T`` from the step count (``step_count``)."""

    def __init__(self, max_steps: int = 1000) -> None:
        super().__init__(STEPS_LEFT)
        self.max_steps = max_steps

    def compute(self, td, prev):
        t = td.numpy("step_count").astype(np.float32)
        return (self.max_steps - t) / self.max_steps


class LocalMap(_Feature):
    """The local map crop (``local_map``: probabilities, unknown 0.5, ``side`` x ``side``
    around the pose estimate) flattened row by row. It goes last in the observation
    (``trailing``), where an agent's CNN finds it (``algo.map_side``)."""

    trailing = True

    def __init__(self, side: int) -> None:
        super().__init__("local_map_flat")
        self.side = int(side)
        self.size = self.side * self.side

    def compute(self, td, prev):
        return td.numpy("local_map").reshape(td.n, self.size)


class Features(Transform):
    """The observation in one pass: the parts of ``features.parts`` (thesis eq. 4.10)
    concatenated into ``observation`` (:meth:`split` gives them back by name; they are not
    keys of their own, since every key of a step costs TorchRL's bookkeeping at every step).

    The parts are the small feature classes above, asked for their values in turn. The
    concatenation is in the order of the parts' keys, sorted, as ``CatTensors`` orders it,
    so checkpoints trained before keep their observation layout; ``trailing`` parts (the
    map crop) come after the others.

    Args:
        parts: The feature objects, in observation order.
        out_key: Key of the concatenation.
    """

    def __init__(self, parts: list[_Feature], out_key: str = "observation") -> None:
        super().__init__(in_keys=[], out_keys=[out_key])
        self.parts, self.out_key = list(parts), out_key
        self._order = sorted(
            range(len(self.parts)),
            key=lambda i: (getattr(self.parts[i], "trailing", False), self.parts[i].out_key),
        )
        self.size = sum(p.size for p in self.parts)
        self._at = self._columns()
        self._by_type = {type(p): p for p in self.parts}

    def _columns(self) -> dict[type, int] | None:
        """Each built-in part's first column, for the compiled path; ``None`` when a part has
        no compiled form (the map crop, a part of one's own)."""
        at, j = {}, 0
        for i in self._order:
            part = self.parts[i]
            if type(part) not in _COMPILED or type(part) in at:
                return None
            at[type(part)] = j
            j += part.size
        return at

    def step_values(self, td: StepArrays, prev: StepArrays) -> dict[str, np.ndarray]:
        """:meth:`values` of a step (not a reset), in one compiled call when every part has
        a compiled form (:func:`~mapexplore.envs.kernels.observe`; the same float32
        arithmetic), else part by part."""
        at = self._at
        if at is None:
            return self.values(td, prev)
        parts = self._by_type
        f32, no = np.zeros((1, 3), np.float32), -1
        lidar, pose = parts.get(LidarDownsample), parts.get(PoseFeature)
        act, left = parts.get(PreviousAction), parts.get(CompletenessRemaining)
        steps = parts.get(StepsRemaining)
        scan = td.numpy(lidar.in_key) if lidar else f32
        out = np.empty((td.n, self.size), np.float32)
        observe(
            out,
            scan,
            lidar.beams(scan.shape[-1]) if lidar else np.zeros(0, np.int64),
            np.float32(lidar.max_range if lidar else 1.0),
            at.get(LidarDownsample, no),
            td.numpy(SLAM_POSE) if pose else f32,
            pose.centre if pose else f32[0],
            pose.half if pose else f32[0],
            at.get(PoseFeature, no),
            prev.numpy("action") if act else f32,
            act.low if act else f32[0],
            act.high if act else f32[0],
            at.get(PreviousAction, no),
            td.numpy(COMPLETENESS) if left else f32,
            np.float32(left.threshold if left else 0.0),
            at.get(CompletenessRemaining, no),
            td.numpy("step_count") if steps else np.zeros((1, 1), np.int64),
            np.float32(steps.max_steps if steps else 1),
            at.get(StepsRemaining, no),
        )
        return {self.out_key: out}

    def values(self, td: StepArrays, prev: StepArrays | None) -> dict[str, np.ndarray]:
        """The parts' concatenation, float32 ``(n, size)``, under ``out_key``."""
        out = np.empty((td.n, self.size), np.float32)
        j = 0
        for i in self._order:
            part = self.parts[i]
            out[:, j : j + part.size] = part.compute(td, prev)
            j += part.size
        return {self.out_key: out}

    def split(self, observation) -> dict:
        """The parts of an observation ``(..., size)`` (a tensor or an array) by their keys,
        each ``(..., part.size)``."""
        out, j = {}, 0
        for i in self._order:
            part = self.parts[i]
            out[part.out_key] = observation[..., j : j + part.size]
            j += part.size
        return out

    def _write(self, td: TensorDictBase, prev: TensorDictBase | None) -> TensorDictBase:
        n = batch_n(td.batch_size)
        before = None if prev is None else StepArrays(prev, n)
        for key, value in self.values(StepArrays(td, n), before).items():
            td.set(key, as_tensor(value, td.batch_size, td.device))
        return td

    def _reset(self, tensordict, tensordict_reset):
        return self._write(tensordict_reset, None)

    def _step(self, tensordict, next_tensordict):
        return self._write(next_tensordict, tensordict)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        b = observation_spec.shape
        observation_spec[self.out_key] = Unbounded((*b, self.size), dtype=torch.float32)
        return observation_spec


#: The parts :func:`~mapexplore.envs.kernels.observe` computes.
_COMPILED = (LidarDownsample, PoseFeature, PreviousAction, CompletenessRemaining, StepsRemaining)
