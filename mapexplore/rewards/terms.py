"""One class per reward term. Each reads what it needs from the previous and the next
tensordict of a step (never from the mapper), returns one value per robot as a numpy array,
and keeps episodic state only where the thesis's formula needs it (``reset``).

Every thesis structure keeps the sparse terminal terms (eq. 4.1): a step that completes the
map pays ``MapCompleted``, a step that crashes pays ``Crashed``, and only other steps pay the
dense terms (see :class:`mapexplore.rewards.Reward`).
"""

from __future__ import annotations

import math

import numpy as np
from tensordict import TensorDictBase

from mapexplore.envs.arrays import StepArrays
from mapexplore.envs.kernels import novelty_candidates

COMPLETENESS, ENTROPY, SCAN, SLAM_POSE = "map_completeness", "map_entropy", "scan", "slam_pose"


def _get(td: TensorDictBase | StepArrays, key: str, n: int) -> np.ndarray:
    if isinstance(td, StepArrays):
        return td.f64(key)  # converted once per step for all the terms
    return td.get(key).detach().cpu().numpy().reshape(n, -1).astype(np.float64)


def _once(td: TensorDictBase | StepArrays, owner, compute) -> np.ndarray:
    """``compute()``, once per step side and term when ``td`` is a :class:`StepArrays`."""
    return td.once(owner, compute) if isinstance(td, StepArrays) else compute()


def _scan_min(td: TensorDictBase | StepArrays, n: int) -> np.ndarray:
    """The nearest range of each robot's scan as float64 ``(n,)`` (the minimum of the
    float32 ranges, taken once per step for every term, then widened exactly)."""
    if isinstance(td, StepArrays):
        return td.scan_min().astype(np.float64)
    return _get(td, SCAN, n).min(axis=1)


class RewardTerm:
    """Base class: ``kind`` is ``"terminal"`` (fires on an event) or ``"dense"``; ``weight``
    multiplies what the term pays (every constructor takes it, default 1)."""

    kind = "dense"
    weight = 1.0

    def reset(self, idx: np.ndarray, td: TensorDictBase, n: int) -> None:
        """Start new episodes for robots ``idx`` (``td`` is the reset tensordict)."""

    def __call__(self, prev: TensorDictBase, nxt: TensorDictBase, n: int) -> np.ndarray:
        raise NotImplementedError


class MapCompleted(RewardTerm):
    """``r_map_completed`` when ``c_t >= C`` (thesis eq. 4.1); the episode ends there.

    Args:
        value: The bonus (thesis tables: +200).
        threshold: Completeness ``C`` (thesis: 0.93).
    """

    kind = "terminal"

    def __init__(self, value: float = 200.0, threshold: float = 0.93, weight: float = 1.0) -> None:
        self.weight = float(weight)
        if not 0 < threshold <= 1:
            raise ValueError(
                f"reward.terms.map_completed.threshold must be in (0, 1], got {threshold}"
            )
        self.value, self.threshold = float(value), float(threshold)

    def fired(self, nxt: TensorDictBase, n: int) -> np.ndarray:
        return _once(nxt, self, lambda: _get(nxt, COMPLETENESS, n)[:, 0] >= self.threshold)

    def __call__(self, prev, nxt, n):
        return np.where(self.fired(nxt, n), self.value, 0.0)


class Crashed(RewardTerm):
    """``r_crashed`` on every step whose nearest lidar range is within ``l_min`` (eq. 4.1).

    Ranges are clipped at the lidar's minimum (0.2 m), which equals the thesis's collision
    threshold, so a crash is ``min(scan) <= l_min``. Crashes do not end the episode.

    Args:
        value: The penalty per crashed step (thesis tables: -1).
        l_min: Collision threshold in metres (thesis: 0.2).
    """

    kind = "terminal"

    def __init__(self, value: float = -1.0, l_min: float = 0.2, weight: float = 1.0) -> None:
        self.weight = float(weight)
        if l_min < 0:
            raise ValueError(f"reward.terms.crashed.l_min must be >= 0, got {l_min}")
        self.value, self.l_min = float(value), float(l_min)

    def fired(self, nxt: TensorDictBase, n: int) -> np.ndarray:
        return _once(nxt, self, lambda: _scan_min(nxt, n) <= self.l_min + 1e-6)

    def __call__(self, prev, nxt, n):
        return np.where(self.fired(nxt, n), self.value, 0.0)


class AreaGain(RewardTerm):
    """Oracle (eq. 4.3): ``scale * (c_t - c_{t-1})``, newly known share of the free area.

    Args:
        scale: 100 pays in percentage points (the thesis's tables).
    """

    def __init__(self, scale: float = 100.0, weight: float = 1.0) -> None:
        self.weight = float(weight)
        self.scale = float(scale)

    def __call__(self, prev, nxt, n):
        return self.scale * (_get(nxt, COMPLETENESS, n) - _get(prev, COMPLETENESS, n))[:, 0]


class InformationGain(RewardTerm):
    """Information gain (eq. 4.5): ``zeta * (H_{t-1} - H_t)``, entropy reduction of the map.

    Entropy is in nats of the published map (unknown cells x ln 2). The default ``zeta``
    makes a whole episode's gain about the oracle's (a 65 m² plan loses ~18,000 nats).

    Args:
        zeta: Scale factor ``ζ``.
    """

    def __init__(self, zeta: float = 0.005, weight: float = 1.0) -> None:
        self.weight = float(weight)
        self.zeta = float(zeta)

    def __call__(self, prev, nxt, n):
        return self.zeta * (_get(prev, ENTROPY, n) - _get(nxt, ENTROPY, n))[:, 0]


class TimePenalty(RewardTerm):
    """A constant per step (thesis §5.2.1's proposed urgency term); weight it negative.

    Args:
        value: Paid every non-terminal step; with the default -1 the weight is the penalty.
    """

    def __init__(self, value: float = -1.0, weight: float = 1.0) -> None:
        self.weight = float(weight)
        self.value = float(value)

    def __call__(self, prev, nxt, n):
        return np.full(n, self.value)


class Idle(RewardTerm):
    """A cost for a step that does not move the robot: ``value`` when the SLAM position
    moves less than ``min_distance`` metres in the step, else 0 (not a thesis term).

    Under the thesis's rewards standing still costs nothing once the start room is seen, and
    a constant :class:`TimePenalty` lowers standing and driving alike; this term charges only
    the steps that stand or turn on the spot. Full speed (0.22 m/s for 0.2 s) moves 0.044 m.

    Args:
        value: Paid on an idle step; with the default -1 the weight is the penalty.
        min_distance: A step that moves less than this (metres) is idle.
    """

    def __init__(self, value: float = -1.0, min_distance: float = 0.01, weight: float = 1.0):
        self.weight = float(weight)
        if not min_distance > 0:
            raise ValueError(f"reward.terms.idle.min_distance must be > 0, got {min_distance}")
        self.value, self.min_distance = float(value), float(min_distance)

    def __call__(self, prev, nxt, n):
        moved = np.hypot(*(_get(nxt, SLAM_POSE, n) - _get(prev, SLAM_POSE, n))[:, :2].T)
        return np.where(moved < self.min_distance, self.value, 0.0)


class Curiosity(RewardTerm):
    """Episodic curiosity (thesis Algorithm 1, eq. 4.6) on the SLAM pose estimate.

    The memory ``M`` starts with the episode's first position. A position farther than ``k``
    from every position in ``M`` is novel: it is appended and pays
    ``alpha * mean_{P in M} d(P_t, P)`` (the mean over ``M`` after appending, as Algorithm 1
    writes it); otherwise the term is 0. Positions whose nearest lidar range is below
    ``wall_margin`` are never novel.

    Args:
        k: Novelty distance in metres (thesis: 0.8 Maze, 1.8 Apartment).
        alpha: Bonus scale ``α`` (default 10: see ``conf/reward/curiosity.yaml``).
        wall_margin: No novelty this close to an obstacle (metres).
        adaptive_k: If set, ``k_t = adaptive_k * mean(scan)`` instead of ``k`` (§6.2.2).
    """

    def __init__(
        self,
        k: float = 0.8,
        alpha: float = 10.0,
        wall_margin: float = 0.3,
        adaptive_k: float | None = None,
        weight: float = 1.0,
    ) -> None:
        self.weight = float(weight)
        if not k > 0:
            raise ValueError(f"reward.terms.curiosity.k must be > 0, got {k}")
        if alpha < 0 or wall_margin < 0:
            raise ValueError("reward.terms.curiosity.alpha and wall_margin must be >= 0")
        if adaptive_k is not None and not adaptive_k > 0:
            raise ValueError(f"reward.terms.curiosity.adaptive_k must be > 0, got {adaptive_k}")
        self.k, self.alpha, self.wall_margin = float(k), float(alpha), float(wall_margin)
        self.adaptive_k = adaptive_k
        self.memory: list[list[tuple[float, float]]] = []
        self._last = np.zeros((0, 2))  # each robot's latest position in M

    def reset(self, idx, td, n):
        if len(self.memory) != n:
            self.memory = [[] for _ in range(n)]
            self._last = np.zeros((n, 2))
        pose = _get(td, SLAM_POSE, n)
        for i in idx:
            self.memory[i] = [(float(pose[i, 0]), float(pose[i, 1]))]
            self._last[i] = self.memory[i][0]

    def novelty_distance(self, scan: np.ndarray) -> np.ndarray:
        if self.adaptive_k is None:
            return np.full(len(scan), self.k)
        return self.adaptive_k * scan.mean(axis=1)

    def __call__(self, prev, nxt, n):
        if len(self.memory) != n:
            raise RuntimeError("Curiosity.reset must run before the first step")
        pose = _get(nxt, SLAM_POSE, n)
        if self.adaptive_k is None:
            ks = np.full(n, self.k)
        else:
            ks = self.novelty_distance(_get(nxt, SCAN, n))
        # Robots next to a wall, or within k of the position they last added, are settled
        # at once (novelty_candidates); only the others search their memory, here.
        idx = np.empty(n, np.int64)
        m = novelty_candidates(pose, self._last, ks, _scan_min(nxt, n), self.wall_margin, idx)
        out = np.zeros(n)
        for i in idx[:m]:
            x, y = pose[i, 0], pose[i, 1]
            mem = self.memory[i]
            d = [math.hypot(x - px, y - py) for px, py in mem]
            if min(d) > ks[i]:
                mem.append((x, y))
                self._last[i] = (x, y)
                out[i] = self.alpha * sum(d) / len(mem)  # the new point adds a 0 distance
        return out


#: The term class for each config key, so that a term can be added from the command line by
#: name alone (``+reward.terms.time_penalty.weight=0.01``); ``_target_`` overrides it.
TERMS: dict[str, type[RewardTerm]] = {
    "map_completed": MapCompleted,
    "crashed": Crashed,
    "area_gain": AreaGain,
    "information_gain": InformationGain,
    "curiosity": Curiosity,
    "time_penalty": TimePenalty,
    "idle": Idle,
}
