"""Log-odds occupancy grids, their inverse sensor model, completeness and entropy.

Definitions used throughout the project:

* A cell is **known** once any beam has updated it (gmapping publishes such cells; never
  observed cells are unknown, ``-1`` in a ROS map).
* The published (ternary) map, as in thesis eq. 2.23: unknown cells have ``p = 0.5``; a known
  cell is **occupied** (``p = 1``) when its occupancy probability exceeds the occupancy
  threshold (0.6), otherwise **free** (``p = 0``).
* **Map completeness** ``c_t`` = (known cells inside the plan's free mask) / (cells of the free
  mask), where the free mask is the plan's reachable free space rasterised on the same grid
  (:attr:`FloorPlan.free_mask`). It is 0 before the first scan and 1 when every free cell has
  been seen.
* **Map entropy** (thesis eq. 4.4) of the published map:
  ``H = -sum_c [p log p + (1-p) log(1-p)]`` in nats, which for a ternary map is
  ``(number of unknown cells) * ln 2``.

The inverse sensor model (see :func:`integrate_scan`): the end cell of a beam that hit
something gets ``l_occ``; every other cell inside the polygon of the scan's end points (the
region the beams swept) gets ``l_free``. Each cell is updated at most once per scan, and hits
take precedence. Counts of known cells are kept incrementally, so completeness and entropy
cost nothing per step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np

from mapexplore.floorplan.model import GridSpec

UNKNOWN, FREE, OCCUPIED = -1, 0, 100  # ROS OccupancyGrid values
#: Scan ids live in int16 stamps (half the memory traffic of int32); they restart here.
STAMP_WRAP = 32000


@dataclass(frozen=True, slots=True)
class GridParams:
    """Inverse sensor model and thresholds (thesis Table B.1: 0.05 m cells, threshold 0.6).

    Args:
        l_occ: Log-odds added to a cell a beam ended in.
        l_free: Log-odds added to a cell a beam passed through (negative).
        l_clamp: Log-odds are clamped to ``[-l_clamp, l_clamp]``.
        occupancy_threshold: A known cell with ``p > threshold`` is occupied.
    """

    l_occ: float = 0.85
    l_free: float = -0.4
    l_clamp: float = 6.0
    occupancy_threshold: float = 0.6

    def __post_init__(self) -> None:
        if not self.l_occ > 0 > self.l_free:
            raise ValueError("slam.grid needs l_occ > 0 > l_free")
        if not 0.5 <= self.occupancy_threshold < 1:
            raise ValueError("slam.grid.occupancy_threshold must be in [0.5, 1)")

    @property
    def occupied_logodds(self) -> float:
        p = self.occupancy_threshold
        return math.log(p / (1 - p))


@numba.njit(cache=True, nogil=True)
def integrate_scan(  # noqa: C901 - a numba kernel: one loop over beams and cells
    logodds: np.ndarray,
    stamp: np.ndarray,
    scan_id: int,
    free_mask: np.ndarray,
    pose: np.ndarray,
    ranges: np.ndarray,
    beam_cos: np.ndarray,
    beam_sin: np.ndarray,
    max_range: float,
    origin_x: float,
    origin_y: float,
    res: float,
    l_occ: float,
    l_free: float,
    clamp: float,
    counts: np.ndarray,
) -> None:
    """Integrate one scan taken at ``pose`` into one grid (in place).

    Hits first: the cell holding each beam's end point gets ``l_occ`` (beams at
    ``max_range`` hit nothing). Then free space: the scan's end points, in angular order,
    form a polygon that is star-shaped around the robot; every cell whose centre lies
    inside it, and that no hit claimed, gets ``l_free``. The polygon is filled by scanlines
    (an edge table bucketed by row, even-odd spans), so each cell is visited once however
    many beams cross it.

    ``stamp`` is 0 for never-seen cells, else the id of the scan that first saw the cell or
    last hit it (so a cell is known iff its stamp is positive, and this scan's hits are the
    cells stamped ``scan_id``); ``scan_id`` must grow by one per call. ``counts``
    is ``[known cells, known cells in the free mask]`` and is kept up to date.
    """
    h, w = logodds.shape
    gx = (pose[0] - origin_x) / res
    gy = (pose[1] - origin_y) / res
    n = ranges.shape[0]
    vx = np.empty(n)
    vy = np.empty(n)
    cy, sy = math.cos(pose[2]) / res, math.sin(pose[2]) / res
    n_known = 0
    n_known_free = 0
    for k in range(n):  # rotate the fixed beam fan (cos/sin of each beam's angle) by the heading
        ca, sa = beam_cos[k], beam_sin[k]
        x = gx + ranges[k] * (cy * ca - sy * sa)
        y = gy + ranges[k] * (sy * ca + cy * sa)
        vx[k] = x
        vy[k] = y
        if ranges[k] < max_range and 0.0 <= x < w and 0.0 <= y < h:
            c = int(x)  # x >= 0: truncation is floor
            r = int(y)
            if stamp[r, c] != scan_id:
                if stamp[r, c] == 0:
                    n_known += 1
                    n_known_free += free_mask[r, c]
                stamp[r, c] = scan_id
                logodds[r, c] = min(logodds[r, c] + l_occ, clamp)
    lf = np.float32(l_free)  # float32 arithmetic on the float32 grid
    lo_min = np.float32(-clamp)
    # Edge table: the rows (centres at r + 0.5) each polygon edge crosses, half-open in y.
    first = np.zeros(h + 1, dtype=np.int64)
    row0 = np.empty(n, dtype=np.int64)
    row1 = np.empty(n, dtype=np.int64)
    for k in range(n):
        ya = vy[k]
        yb = vy[k + 1] if k + 1 < n else vy[0]
        lo_y, hi_y = (ya, yb) if ya < yb else (yb, ya)
        r0 = max(int(math.ceil(lo_y - 0.5)), 0)
        r1 = min(int(math.ceil(hi_y - 0.5)) - 1, h - 1)
        row0[k] = r0
        row1[k] = r1
        for r in range(r0, r1 + 1):
            first[r + 1] += 1
    for r in range(h):
        first[r + 1] += first[r]
    xs = np.empty(first[h])
    fill = first[:h].copy()
    for k in range(n):
        r0, r1 = row0[k], row1[k]
        if r1 < r0:
            continue
        j = k + 1 if k + 1 < n else 0
        ya = vy[k]
        slope = (vx[j] - vx[k]) / (vy[j] - ya)
        for r in range(r0, r1 + 1):
            xs[fill[r]] = vx[k] + (r + 0.5 - ya) * slope
            fill[r] += 1
    for r in range(h):
        lo, hi = first[r], first[r + 1]
        for i in range(lo + 1, hi):  # insertion sort: a row has few crossings
            x = xs[i]
            j = i - 1
            while j >= lo and xs[j] > x:
                xs[j + 1] = xs[j]
                j -= 1
            xs[j + 1] = x
        for i in range(lo, hi - 1, 2):
            c0 = max(int(math.ceil(xs[i] - 0.5)), 0)
            c1 = min(int(math.ceil(xs[i + 1] - 0.5)) - 1, w - 1)
            row_stamp = stamp[r]
            row_lo = logodds[r]
            row_free = free_mask[r]
            for c in range(c0, c1 + 1):
                st = row_stamp[c]
                if st != scan_id:  # not a hit of this scan
                    if st == 0:  # first sight; known cells keep their stamp (fewer writes)
                        n_known += 1
                        n_known_free += row_free[c]
                        row_stamp[c] = scan_id
                    v = row_lo[c] + lf
                    row_lo[c] = v if v > lo_min else lo_min
    counts[0] += n_known
    counts[1] += n_known_free


@numba.njit(cache=True, nogil=True)
def integrate_scans(
    logodds,
    stamp,
    scan_ids,
    free_masks,
    owner,
    idx,
    poses,
    ranges,
    beam_cos,
    beam_sin,
    max_range,
    origin_x,
    origin_y,
    res,
    l_occ,
    l_free,
    clamp,
    counts,
):  # pragma: no cover - compiled
    """:func:`integrate_scan` for grids ``idx[j]`` with ``poses[j]`` and ``ranges[j]``; grid
    ``i`` counts completeness against ``free_masks[owner[i]]``."""
    for j in range(idx.shape[0]):
        i = idx[j]
        if scan_ids[i] >= STAMP_WRAP:  # keep ids in int16: known cells become "seen once"
            g = stamp[i]
            for r in range(g.shape[0]):
                for c in range(g.shape[1]):
                    if g[r, c] != 0:
                        g[r, c] = 1
            scan_ids[i] = 1
        scan_ids[i] += 1
        integrate_scan(
            logodds[i],
            stamp[i],
            scan_ids[i],
            free_masks[owner[i]],
            poses[j],
            ranges[j],
            beam_cos,
            beam_sin,
            max_range,
            origin_x,
            origin_y,
            res,
            l_occ,
            l_free,
            clamp,
            counts[i],
        )


class OccupancyGrids:
    """``n`` log-odds grids on one :class:`GridSpec`, with incremental known-cell counts.

    Args:
        spec: The grid geometry.
        n: Number of grids (one per robot, or per particle).
        free_mask: Cells of the plan's free space, for completeness.
        params: Inverse sensor model.

    Every grid counts completeness against one free mask: the plan's, or, after
    :meth:`own_masks`, its robot's (robots with their own plans).
    """

    def __init__(
        self, spec: GridSpec, n: int, free_mask: np.ndarray, params: GridParams | None = None
    ) -> None:
        if free_mask.shape != spec.shape:
            raise ValueError(f"free mask shape {free_mask.shape} != grid shape {spec.shape}")
        self.spec = spec
        self.params = params or GridParams()
        self.free_masks = np.ascontiguousarray(free_mask[None], dtype=np.bool_)
        self.free_totals = np.array([int(free_mask.sum())])
        self.owner = np.zeros(n, dtype=np.int64)
        self.logodds = np.zeros((n, *spec.shape), dtype=np.float32)
        self.stamp = np.zeros((n, *spec.shape), dtype=np.int16)  # see integrate_scan; 0 = unknown
        self._scan_id = np.zeros(n, dtype=np.int64)
        self.counts = np.zeros((n, 2), dtype=np.int64)  # known cells, known free-mask cells
        self._fan: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    @property
    def n(self) -> int:
        return self.logodds.shape[0]

    @property
    def free_mask(self) -> np.ndarray:
        """The free mask of grid 0."""
        return self.free_masks[self.owner[0]]

    def own_masks(self, owner: np.ndarray) -> None:
        """Give each owner (robot) a free mask of its own, starting as the current one; grid
        ``i`` belongs to ``owner[i]``."""
        owner = np.asarray(owner, dtype=np.int64)
        k = int(owner.max()) + 1
        self.free_masks = np.ascontiguousarray(np.repeat(self.free_masks[:1], k, axis=0))
        self.free_totals = np.repeat(self.free_totals[:1], k)
        self.owner = owner

    def set_free_mask(self, k: int, mask: np.ndarray) -> None:
        """Owner ``k``'s free mask becomes ``mask`` (its robot has a new plan; clear its grids)."""
        if mask.shape != self.spec.shape:
            raise ValueError(f"free mask shape {mask.shape} != grid shape {self.spec.shape}")
        self.free_masks[k] = mask
        self.free_totals[k] = int(mask.sum())

    def clear(self, idx: np.ndarray) -> None:
        self.logodds[idx] = 0.0
        self.stamp[idx] = 0
        self._scan_id[idx] = 0
        self.counts[idx] = 0

    def copy_rows(self, src: np.ndarray, dst: np.ndarray) -> None:
        """Grid ``dst[j]`` becomes a copy of grid ``src[j]`` (particle resampling). Only rows
        that change are copied; the sources are gathered before any is overwritten."""
        moved = np.asarray(src) != np.asarray(dst)
        if not moved.any():
            return
        s, d = np.asarray(src)[moved], np.asarray(dst)[moved]
        for a in (self.logodds, self.stamp, self._scan_id, self.counts):
            a[d] = a[s]  # fancy indexing on the right gathers a copy first

    def integrate(
        self,
        idx: np.ndarray,
        poses: np.ndarray,
        ranges: np.ndarray,
        angles: np.ndarray,
        max_range: float,
    ) -> None:
        """Integrate scan ``ranges[j]`` taken at ``poses[j]`` into grid ``idx[j]``, for all j.

        ``angles`` are the beam angles relative to the heading (one array for all scans).
        """
        spec, p = self.spec, self.params
        if self._fan is None or self._fan[0] is not angles:
            self._fan = (angles, np.cos(angles), np.sin(angles))
        integrate_scans(
            self.logodds,
            self.stamp,
            self._scan_id,
            self.free_masks,
            self.owner,
            np.ascontiguousarray(idx, dtype=np.int64),
            np.ascontiguousarray(poses, dtype=np.float64).reshape(-1, 3),
            np.ascontiguousarray(ranges).reshape(len(idx), -1),
            self._fan[1],
            self._fan[2],
            max_range,
            spec.origin_x,
            spec.origin_y,
            spec.resolution,
            p.l_occ,
            p.l_free,
            p.l_clamp,
            self.counts,
        )

    def completeness(self) -> np.ndarray:
        """Map completeness ``c_t`` of each grid, in ``[0, 1]``."""
        return self.counts[:, 1] / np.maximum(self.free_totals[self.owner], 1)

    def entropy(self) -> np.ndarray:
        """Entropy (nats) of each published ternary map: unknown cells times ``ln 2``."""
        cells = self.spec.width * self.spec.height
        return (cells - self.counts[:, 0]) * math.log(2.0)

    def ternary(self, i: int) -> np.ndarray:
        """The published map of grid ``i``: int8 ``-1`` unknown, ``0`` free, ``100`` occupied."""
        return ternary_map(self.logodds[i], self.stamp[i] > 0, self.params.occupied_logodds)


def ternary_map(logodds: np.ndarray, known: np.ndarray, occupied_logodds: float) -> np.ndarray:
    """Threshold log-odds into the ROS ternary convention (row 0 = lowest y)."""
    out = np.full(logodds.shape, UNKNOWN, dtype=np.int8)
    out[known] = FREE
    out[known & (logodds > occupied_logodds)] = OCCUPIED
    return out


def probabilities(ternary: np.ndarray) -> np.ndarray:
    """Thesis eq. 2.23: ``p = 0.5`` unknown, ``0`` free, ``1`` occupied."""
    p = np.full(ternary.shape, 0.5)
    p[ternary == FREE] = 0.0
    p[ternary == OCCUPIED] = 1.0
    return p


def map_entropy(p: np.ndarray) -> float:
    """Thesis eq. 4.4 over any probability grid, in nats (``0 log 0 = 0``)."""
    p = np.asarray(p, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = -(p * np.log(p) + (1 - p) * np.log(1 - p))
    return float(np.nan_to_num(h, nan=0.0).sum())


def map_completeness(ternary: np.ndarray, free_mask: np.ndarray) -> float:
    """Share of ``free_mask`` cells that are known in ``ternary``."""
    total = int(free_mask.sum())
    return float(((ternary != UNKNOWN) & free_mask).sum()) / max(total, 1)


def save_ros_map(ternary: np.ndarray, spec: GridSpec, stem: str | Path) -> tuple[Path, Path]:
    """Write ``stem.pgm`` + ``stem.yaml`` in ROS ``map_server`` format; return both paths.

    Values follow ``map_saver``: occupied 0 (black), free 254, unknown 205, with
    ``negate: 0``, ``occupied_thresh: 0.65``, ``free_thresh: 0.196``.
    """
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    img = np.full(ternary.shape, 205, dtype=np.uint8)
    img[ternary == FREE] = 254
    img[ternary == OCCUPIED] = 0
    img = img[::-1]  # image row 0 is the top (largest y)
    pgm = stem.with_suffix(".pgm")
    with open(pgm, "wb") as f:
        f.write(f"P5\n{img.shape[1]} {img.shape[0]}\n255\n".encode())
        f.write(img.tobytes())
    yml = stem.with_suffix(".yaml")
    yml.write_text(
        f"image: {pgm.name}\n"
        f"resolution: {spec.resolution}\n"
        f"origin: [{spec.origin_x}, {spec.origin_y}, 0.0]\n"
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\nmode: trinary\n"
    )
    return pgm, yml
