"""A 360° planar lidar, exact against the walls' rectangles.

The kernel is compiled with numba. For every wall edge that faces the robot it works out the
arc of beams the edge subtends and intersects only those beams with it, so the cost is
``edges + beams x depth complexity`` rather than ``edges x beams``. A vectorised numpy
version of the same ray-segment test needs about 1-2 ms per 720-beam scan on an apartment's
~60 edges facing the robot; this kernel needs tens of microseconds, which is what lets one
core simulate thousands of steps per second.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True, slots=True)
class LidarParams:
    """Lidar configuration (thesis Table B.1).

    Args:
        num_beams: Beams over 360°, beam 0 straight ahead, counter-clockwise.
        min_range: Readings below this are reported as this (metres).
        max_range: Beams that hit nothing within this read this (metres).
        noise_std: Standard deviation of additive Gaussian range noise (metres); 0 allowed.
    """

    num_beams: int = 720
    min_range: float = 0.2
    max_range: float = 10.0
    noise_std: float = 0.0

    def __post_init__(self) -> None:
        if self.num_beams < 1:
            raise ValueError(f"lidar.num_beams must be >= 1, got {self.num_beams}")
        if not 0 <= self.min_range < self.max_range:
            raise ValueError(
                f"lidar ranges must satisfy 0 <= min_range < max_range, got "
                f"{self.min_range}, {self.max_range}"
            )
        if self.noise_std < 0:
            raise ValueError(f"lidar.noise_std must be >= 0, got {self.noise_std}")

    @property
    def angles(self) -> np.ndarray:
        """Beam angles relative to the robot heading, in radians."""
        return np.arange(self.num_beams) * (TWO_PI / self.num_beams)


@numba.njit(cache=True, nogil=True)
def _scan_one(
    edges: np.ndarray,
    x: float,
    y: float,
    yaw: float,
    dxs: np.ndarray,
    dys: np.ndarray,
    out: np.ndarray,
) -> None:
    """Exact first-hit distances of the beams ``(dxs, dys)`` from ``(x, y)`` against ``edges``.

    ``edges`` ``[x0, y0, x1, y1]`` have free space on their right, as the edges of a
    counter-clockwise wall rectangle do. An edge with the robot on its left is a back face and
    is skipped (a front face of the same solid is nearer). Seen from the right, an edge runs
    clockwise, so its beams go from the angle of its end ``b`` counter-clockwise to that of
    ``a``.
    """
    n = out.shape[0]
    step = TWO_PI / n
    for k in range(n):
        out[k] = np.inf
    for e in range(edges.shape[0]):
        ax = edges[e, 0] - x
        ay = edges[e, 1] - y
        ex = edges[e, 2] - edges[e, 0]
        ey = edges[e, 3] - edges[e, 1]
        cross_ae = ax * ey - ay * ex  # (a - o) x e; < 0 when o is on the edge's right
        if cross_ae >= 0.0:
            continue
        bx = ax + ex
        by = ay + ey
        start = math.atan2(by, bx) - yaw
        start -= TWO_PI * math.floor(start / TWO_PI)
        span = (math.atan2(ay, ax) - math.atan2(by, bx)) % TWO_PI
        k0 = int(math.ceil(start / step - 1e-9))
        k1 = int(math.floor((start + span) / step + 1e-9))
        for kk in range(k0, k1 + 1):
            k = kk if kk < n else kk - n  # k0 < n and the arc spans less than a turn
            denom = dxs[k] * ey - dys[k] * ex
            # t = cross_ae / denom with both negative; t < out[k] <=> cross_ae > out[k] * denom,
            # so the division is paid only for a nearer hit.
            if denom < 0.0 and cross_ae > out[k] * denom:
                out[k] = cross_ae / denom


@numba.njit(cache=True, nogil=True)
def scan_batch(
    edges: np.ndarray,
    edge_lo: np.ndarray,
    edge_hi: np.ndarray,
    poses: np.ndarray,
    cos_k: np.ndarray,
    sin_k: np.ndarray,
    min_range: float,
    max_range: float,
) -> np.ndarray:
    """Noise-free float32 ranges ``(N, n)`` for poses ``(N, 3)``, clipped to
    ``[min_range, max_range]`` (beams that hit nothing read ``max_range``). Pose ``i`` sees
    the edges ``edges[edge_lo[i]:edge_hi[i]]`` (its robot's plan). ``cos_k`` and ``sin_k``
    hold the cosine and sine of each beam's angle relative to the heading."""
    n = cos_k.shape[0]
    out = np.empty((poses.shape[0], n), dtype=np.float32)
    hit = np.empty(n)
    dxs = np.empty(n)
    dys = np.empty(n)
    for i in range(poses.shape[0]):
        yaw = poses[i, 2]
        c, s = math.cos(yaw), math.sin(yaw)
        for k in range(n):  # rotate the beam fan instead of n cos/sin calls
            dxs[k] = c * cos_k[k] - s * sin_k[k]
            dys[k] = s * cos_k[k] + c * sin_k[k]
        own = edges[edge_lo[i] : edge_hi[i]]
        _scan_one(own, poses[i, 0], poses[i, 1], yaw, dxs, dys, hit)
        for k in range(n):
            out[i, k] = min(max(hit[k], min_range), max_range)
    return out


class Lidar:
    """Simulated lidar over a fixed set of wall edges.

    >>> import numpy as np
    >>> room = np.array([[-1, -1, -1, 1], [-1, 1, 1, 1], [1, 1, 1, -1], [1, -1, -1, -1.0]])
    >>> lidar = Lidar(room, LidarParams(num_beams=4))  # clockwise: free space inside
    >>> lidar.scan(np.zeros((1, 3)), np.random.default_rng(0)).round(3).tolist()
    [[1.0, 1.0, 1.0, 1.0]]

    Args:
        edges: ``(E, 4)`` segments with free space on their right (see ``FloorPlan.wall_edges``),
            seen by every pose; or one such array per robot (a plan per robot), row ``i`` of
            the poses then sees ``edges[i]``.
        params: Beam count, range limits and noise.
    """

    def __init__(self, edges: np.ndarray | list[np.ndarray], params: LidarParams) -> None:
        self.per_robot = isinstance(edges, list | tuple)
        self._sets = [np.asarray(e, dtype=np.float64) for e in edges] if self.per_robot else []
        self.edges = np.ascontiguousarray(edges if not self.per_robot else self._sets[0], float)
        self._index: tuple[np.ndarray, np.ndarray] | None = None
        self.params = params
        self._cos, self._sin = np.cos(params.angles), np.sin(params.angles)

    def assign(self, i: int, edges: np.ndarray) -> None:
        """Robot ``i`` sees ``edges`` from now on (a lidar built with edges per robot)."""
        if not self.per_robot:
            raise RuntimeError("assign needs a lidar built with edges per robot")
        self._sets[i] = np.asarray(edges, dtype=np.float64)
        self._index = None

    def _edges_for(self, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if not self.per_robot:  # every pose sees every edge; the ranges made once per count
            if self._index is None or len(self._index[0]) != count:
                e = len(self.edges)
                self._index = (np.zeros(count, np.int64), np.full(count, e, np.int64))
            return self.edges, *self._index
        if self._index is None:  # one concatenation per plan change, not per scan
            sizes = np.array([len(e) for e in self._sets], dtype=np.int64)
            hi = np.cumsum(sizes)
            self.edges = np.ascontiguousarray(np.concatenate(self._sets))
            self._index = (hi - sizes, hi)
        if count != len(self._sets):
            raise ValueError(f"{count} poses for a lidar with edges for {len(self._sets)} robots")
        return self.edges, *self._index

    def exact(self, poses: np.ndarray) -> np.ndarray:
        """Noise-free ranges clipped to ``[min_range, max_range]``."""
        p = self.params
        poses = np.ascontiguousarray(poses, dtype=np.float64).reshape(-1, 3)
        edges, lo, hi = self._edges_for(len(poses))
        return scan_batch(edges, lo, hi, poses, self._cos, self._sin, p.min_range, p.max_range)

    def scan(self, poses: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Ranges ``(N, num_beams)`` with Gaussian noise, clipped; beams that miss read max."""
        p = self.params
        ranges = self.exact(poses)
        if p.noise_std > 0:
            hit = ranges < p.max_range
            noisy = ranges + rng.normal(0.0, p.noise_std, ranges.shape).astype(np.float32)
            ranges = np.where(hit, np.clip(noisy, p.min_range, p.max_range), ranges)
        return ranges
