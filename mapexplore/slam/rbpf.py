"""A gmapping-like Rao-Blackwellised particle filter (thesis §2.4; Grisetti et al. 2005, 2007).

Each particle carries a pose and its own occupancy grid (rows of one
:class:`~mapexplore.slam.grid.OccupancyGrids`). A scan is processed once the odometry has
moved ``linear_update`` metres or turned ``angular_update`` radians since the last one:

1. **Proposal**: every particle's pose is moved by the odometry increment through the
   odometry motion model with the filter's noise (``motion``: α1..α4), then improved by scan
   matching the new scan against that particle's map — a hill climb over (x, y, θ) with
   halving steps (gmapping's ``optimize``), scoring ``match_beams`` evenly spaced beams by how
   close their end points fall to occupied cells within ``kernel`` cells.
2. **Weights**: ``log w += L / gain``, ``L`` the scan's log-likelihood at the matched pose
   (each end point ``-d² / 2σ²``, ``d`` to the nearest occupied cell of the window, capped).
3. **Resampling** when ``N_eff = 1 / Σ w²`` falls below ``resample_threshold · N`` (thesis eq.
   2.22): systematic resampling. Maps are copied only then, and only for the particles that
   are duplicated (copy on resample).
4. **Mapping**: the scan is integrated into every particle's grid at its pose.

Between processed scans the published pose is the best particle's pose moved by the
odometry increment; the published map is the best (highest-weight) particle's. Memory:
``N x H x W x 6`` bytes per robot (float32 log-odds + int16 stamps): 80 particles on the
apartment's 0.05 m grid (about 48,000 cells) hold 23 MB.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from mapexplore.floorplan.model import FloorPlan
from mapexplore.sensors.lidar import LidarParams
from mapexplore.sensors.odometry import _integrate
from mapexplore.slam.grid import GridParams, OccupancyGrids


@dataclass(frozen=True)
class RBPFParams:
    """The filter's parameters (``conf/slam/rbpf.yaml``; thesis Table B.1 where it says)."""

    particles: int = 80
    linear_update: float = 0.05
    angular_update: float = 0.05
    resample_threshold: float = 0.5
    motion: tuple[float, float, float, float] = (0.03, 0.03, 0.03, 0.01)
    match_beams: int = 40
    kernel: int = 1
    sigma: float = 0.05
    gain: float = 3.0
    linear_step: float = 0.05
    angular_step: float = 0.05
    refinements: int = 3
    seed: int = 0

    def __post_init__(self) -> None:
        if self.particles < 1:
            raise ValueError("slam.particles must be at least 1")
        if not 0 < self.resample_threshold <= 1:
            raise ValueError("slam.resample_threshold must be in (0, 1]")


#: A small pull towards cell centres breaks the ties of the box distance (flat inside a cell).
CENTRE_WEIGHT = 0.1


@numba.njit(cache=True, nogil=True)
def _loglik(lo, st, occ, pose, ranges, bcos, bsin, max_range, ox, oy, res, kernel, sigma):
    """Scan log-likelihood and match score of ``ranges`` at ``pose`` on one grid."""
    h, w = lo.shape
    c, s = math.cos(pose[2]), math.sin(pose[2])
    inv2s2 = 1.0 / (2.0 * sigma * sigma)
    cap = ((kernel + 1) * res) ** 2
    ll = 0.0
    score = 0.0
    for k in range(ranges.shape[0]):
        r = ranges[k]
        if r >= max_range:
            continue
        ex = pose[0] + r * (c * bcos[k] - s * bsin[k])
        ey = pose[1] + r * (s * bcos[k] + c * bsin[k])
        gx = (ex - ox) / res
        gy = (ey - oy) / res
        col = int(math.floor(gx))
        row = int(math.floor(gy))
        best = cap
        for dr in range(-kernel, kernel + 1):
            rr = row + dr
            if rr < 0 or rr >= h:
                continue
            for dc in range(-kernel, kernel + 1):
                cc = col + dc
                if cc < 0 or cc >= w:
                    continue
                if lo[rr, cc] > occ:  # unknown cells hold 0 < occ: no stamp needed
                    # distance to the cell's box, not its centre: the wall surface lies
                    # anywhere in the hit cell, and centres would bias the match by up to
                    # half a cell
                    ax = abs(cc + 0.5 - gx)
                    ay = abs(rr + 0.5 - gy)
                    dx = max(ax - 0.5, 0.0) * res
                    dy = max(ay - 0.5, 0.0) * res
                    d2 = dx * dx + dy * dy + CENTRE_WEIGHT * (ax * ax + ay * ay) * res * res
                    if d2 < best:
                        best = d2
        ll -= best * inv2s2
        if best < cap:
            score += math.exp(-best * inv2s2)
    return ll, score


@numba.njit(cache=True, nogil=True)
def match_particles(
    logodds,
    stamp,
    rows,
    poses,
    ranges,
    bcos,
    bsin,
    max_range,
    ox,
    oy,
    res,
    occ,
    kernel,
    sigma,
    lstep,
    astep,
    refinements,
    out_ll,
):  # pragma: no cover - compiled
    """Hill-climb each particle's pose (``poses[j]``, grid ``rows[j]``) to the best match
    score; write the matched poses in place and their log-likelihoods into ``out_ll``."""
    moves = np.array(
        [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0],
         [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]
    )  # fmt: skip
    cand = np.empty(3)
    for j in range(poses.shape[0]):
        g = rows[j]
        lo, st = logodds[g], stamp[g]
        cur = poses[j].copy()
        ll, best = _loglik(
            lo, st, occ, cur, ranges, bcos, bsin, max_range, ox, oy, res, kernel, sigma
        )
        ls, as_ = lstep, astep
        for _ in range(refinements):
            for _ in range(20):
                improved = False
                for m in range(6):
                    cand[0] = cur[0] + moves[m, 0] * ls
                    cand[1] = cur[1] + moves[m, 1] * ls
                    cand[2] = cur[2] + moves[m, 2] * as_
                    cl, cs = _loglik(
                        lo, st, occ, cand, ranges, bcos, bsin, max_range, ox, oy, res, kernel, sigma
                    )
                    if cs > best:
                        best, ll = cs, cl
                        cur[0], cur[1], cur[2] = cand[0], cand[1], cand[2]
                        improved = True
                if not improved:
                    break
            ls *= 0.5
            as_ *= 0.5
        poses[j, 0], poses[j, 1] = cur[0], cur[1]
        poses[j, 2] = (cur[2] + math.pi) % (2.0 * math.pi) - math.pi
        out_ll[j] = ll


def systematic_resample(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Indices drawn by systematic (low-variance) resampling of normalised ``weights``."""
    n = len(weights)
    positions = (rng.random() + np.arange(n)) / n
    cumulative = np.cumsum(weights)
    cumulative[-1] = 1.0
    return np.searchsorted(cumulative, positions, side="right").clip(0, n - 1)


def n_eff(weights: np.ndarray) -> float:
    """Effective sample size ``1 / Σ w²`` of normalised weights (thesis eq. 2.22)."""
    return float(1.0 / np.sum(np.square(weights)))


def needs_resampling(weights: np.ndarray, threshold: float) -> bool:
    """Resample when ``N_eff < threshold * N`` (strictly below)."""
    return n_eff(weights) < threshold * len(weights)


@dataclass
class _Filter:
    poses: np.ndarray  # (P, 3)
    log_w: np.ndarray  # (P,)
    last_odom: np.ndarray  # (3,) odometry at the last processed scan
    odom: np.ndarray  # (3,) latest odometry
    n_eff: float = 0.0
    resamples: int = 0
    scans: int = 0
    best: int = 0


class RBPFMapper:
    """The particle-filter mapper; same seam as :class:`~mapexplore.slam.mappers.PoseMapper`.

    Args:
        plan: The floor plan (grid and free mask).
        n: Number of robots (one filter each).
        lidar: Lidar geometry.
        grid: Inverse sensor model.
        params: :class:`RBPFParams` (or the same fields as keywords).
    """

    def __init__(
        self,
        plan: FloorPlan,
        n: int,
        lidar: LidarParams | None = None,
        grid: GridParams | None = None,
        params: RBPFParams | None = None,
        **kwargs,
    ) -> None:
        if kwargs:
            if "motion" in kwargs:
                kwargs["motion"] = tuple(float(v) for v in kwargs["motion"])
            params = RBPFParams(**kwargs)
        self.params = p = params or RBPFParams()
        self.lidar = lidar or LidarParams()
        self.spec = plan.grid
        self._n = n
        self.grids = OccupancyGrids(plan.grid, n * p.particles, plan.free_mask, grid)
        self.angles = self.lidar.angles
        step = max(1, len(self.angles) // p.match_beams)
        self._sub = np.arange(0, len(self.angles), step)
        self._bcos = np.cos(self.angles[self._sub])
        self._bsin = np.sin(self.angles[self._sub])
        self.rng = np.random.default_rng(p.seed)
        self.pose = np.zeros((n, 3))
        self.filters = [
            _Filter(np.zeros((p.particles, 3)), np.zeros(p.particles), np.zeros(3), np.zeros(3))
            for _ in range(n)
        ]

    @property
    def n(self) -> int:
        return self._n

    def use_plans(self, plans: list[FloorPlan], idx: np.ndarray | None = None) -> None:
        """Robot ``idx[j]`` maps ``plans[j]`` from its next reset (a plan per robot); all
        robots, in order, without ``idx``."""
        if len(self.grids.free_totals) < self._n:
            self.grids.own_masks(np.repeat(np.arange(self._n), self.params.particles))
        for i, plan in zip(range(self._n) if idx is None else idx, plans, strict=True):
            self.grids.set_free_mask(int(i), plan.free_mask)

    def _rows(self, i: int) -> np.ndarray:
        P = self.params.particles
        return np.arange(i * P, (i + 1) * P)

    # ------------------------------------------------------------------ the seam
    def reset(self, idx, scans, odom_poses, true_poses) -> None:
        """Start robots ``idx`` afresh: every particle at the start pose (the first odometry
        reading, which equals the true start pose), empty maps, then the first scan."""
        P = self.params.particles
        for j, i in enumerate(np.asarray(idx)):
            rows = self._rows(i)
            self.grids.clear(rows)
            f = self.filters[i]
            f.poses[:] = odom_poses[j]
            f.log_w[:] = 0.0
            f.last_odom[:] = f.odom[:] = odom_poses[j]
            f.n_eff, f.resamples, f.scans, f.best = float(P), 0, 1, 0
            self.grids.integrate(
                rows, f.poses, np.repeat(scans[j][None], P, 0), self.angles, self.lidar.max_range
            )
            self.pose[i] = f.poses[0]

    def update(self, scans, odom_poses, true_poses) -> None:
        p = self.params
        for i in range(self._n):
            f = self.filters[i]
            f.odom[:] = odom_poses[i]
            dx, dy = f.odom[:2] - f.last_odom[:2]
            dth = (f.odom[2] - f.last_odom[2] + math.pi) % (2 * math.pi) - math.pi
            if math.hypot(dx, dy) >= p.linear_update or abs(dth) >= p.angular_update:
                self._process(i, scans[i])
            self.pose[i] = _compose_increment(f.poses[f.best], f.last_odom, f.odom)

    def _process(self, i: int, scan: np.ndarray) -> None:
        p, f, spec = self.params, self.filters[i], self.spec
        P = p.particles
        rows = self._rows(i)
        last = np.repeat(f.last_odom[None], P, 0)
        now = np.repeat(f.odom[None], P, 0)
        a1, a2, a3, a4 = p.motion
        _integrate(f.poses, last, now, self.rng.standard_normal((3, P)), a1, a2, a3, a4)
        ll = np.empty(P)
        match_particles(
            self.grids.logodds,
            self.grids.stamp,
            rows,
            f.poses,
            np.ascontiguousarray(scan[self._sub], dtype=np.float64),
            self._bcos,
            self._bsin,
            self.lidar.max_range,
            spec.origin_x,
            spec.origin_y,
            spec.resolution,
            self.grids.params.occupied_logodds,
            p.kernel,
            p.sigma,
            p.linear_step,
            p.angular_step,
            p.refinements,
            ll,
        )
        f.log_w += ll / p.gain
        f.log_w -= f.log_w.max()
        w = np.exp(f.log_w)
        w /= w.sum()
        f.n_eff = n_eff(w)
        if needs_resampling(w, p.resample_threshold):
            keep = systematic_resample(w, self.rng)
            self.grids.copy_rows(rows[keep], rows)
            f.poses[:] = f.poses[keep]
            f.log_w[:] = 0.0
            f.resamples += 1
            w = np.full(P, 1.0 / P)
        f.best = int(np.argmax(w))
        self.grids.integrate(
            rows, f.poses, np.repeat(scan[None], P, 0), self.angles, self.lidar.max_range
        )
        f.last_odom[:] = f.odom
        f.scans += 1

    def completeness(self) -> np.ndarray:
        c = self.grids.completeness()
        return np.array([c[self._rows(i)[self.filters[i].best]] for i in range(self._n)])

    def entropy(self) -> np.ndarray:
        e = self.grids.entropy()
        return np.array([e[self._rows(i)[self.filters[i].best]] for i in range(self._n)])

    def ternary(self, i: int) -> np.ndarray:
        return self.grids.ternary(int(self._rows(i)[self.filters[i].best]))

    def n_eff(self) -> np.ndarray:
        """Each robot's effective sample size after its last processed scan."""
        return np.array([f.n_eff for f in self.filters])

    def diagnostics(self) -> dict[str, np.ndarray]:
        """Per robot: ``n_eff``, processed ``scans`` and ``resamples`` so far."""
        return {
            "n_eff": self.n_eff(),
            "scans": np.array([f.scans for f in self.filters]),
            "resamples": np.array([f.resamples for f in self.filters]),
        }

    def memory_bytes(self) -> int:
        g = self.grids
        return int(g.logodds.nbytes + g.stamp.nbytes)


def _compose_increment(pose: np.ndarray, odom_from: np.ndarray, odom_to: np.ndarray):
    """``pose`` moved by the odometry increment ``odom_from -> odom_to`` (in the robot frame)."""
    dx, dy = odom_to[:2] - odom_from[:2]
    c, s = math.cos(odom_from[2]), math.sin(odom_from[2])
    lx, ly = c * dx + s * dy, -s * dx + c * dy  # increment in the old odometry frame
    dth = (odom_to[2] - odom_from[2] + math.pi) % (2 * math.pi) - math.pi
    c, s = math.cos(pose[2]), math.sin(pose[2])
    yaw = (pose[2] + dth + math.pi) % (2 * math.pi) - math.pi
    return np.array([pose[0] + c * lx - s * ly, pose[1] + s * lx + c * ly, yaw])
