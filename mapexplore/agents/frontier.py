"""Frontier-based exploration (Yamauchi 1997), the thesis's classical baseline.

The explorer reads the same SLAM outputs the learning agents' rewards read (``slam_map``,
the ternary published map, and ``slam_pose``) and writes a (v, ω) setpoint, so it runs in the
same env and is judged by the same metrics.

One decision cycle:

1. **Frontiers** (:func:`find_frontiers`): known-free cells with an unknown 4-neighbour,
   grouped into 8-connected regions (``scipy.ndimage.label``); regions smaller than
   ``min_frontier_size`` metres are ignored.
2. **Costs** (:func:`traversal_costs`): cells closer to an occupied cell than the robot
   radius plus ``inflation_margin`` are impassable (``scipy.ndimage.distance_transform_edt``);
   free cells within ``wall_clearance`` of a wall cost more, so paths keep to the middle of
   doors and corridors. Unknown cells are impassable: the robot only drives where it has seen.
3. **Target**: one Dijkstra from the robot (``skimage.graph.MCP_Geometric``) gives the path
   length to every cell; each region is scored like explore_lite,
   ``potential_scale * distance - gain_scale * size`` (metres), and the best region's closest
   reachable cell is the goal. Goals within ``blacklist_radius`` of a blacklisted one are
   skipped.
4. **Following**: pure pursuit on the traced-back path (``lookahead`` metres ahead); turn on
   the spot when the heading error exceeds ``rotate_threshold``.

The plan is recomputed every ``planner_every`` steps and whenever the goal is reached or the
path runs into a newly seen wall. A goal is blacklisted when, for ``progress_timeout`` steps,
its path length has not shrunk by ``min_progress`` and the map has not grown by
``min_new_area`` m² (a frontier that recedes down a corridor is progress). When no reachable
frontier remains the explorer stops and :attr:`FrontierExplorer.finished` is set, which the
evaluation records as ``end_reason = no_frontier``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch
from scipy import ndimage
from tensordict import TensorDictBase

from mapexplore.floorplan.model import GridSpec
from mapexplore.slam.grid import FREE, OCCUPIED, UNKNOWN

_FOUR = ndimage.generate_binary_structure(2, 1)
_EIGHT = ndimage.generate_binary_structure(2, 2)


@dataclass
class FrontierParams:
    """Knobs of the explorer (``conf/algo/frontier.yaml``); distances in metres.

    The explore_lite names: ``min_frontier_size``, ``potential_scale``, ``gain_scale``,
    ``progress_timeout`` (here in control steps of 0.2 s) and the planner frequency as
    ``planner_every`` (steps between re-plans).
    """

    min_frontier_size: float = 0.3
    potential_scale: float = 3.0
    gain_scale: float = 1.0
    progress_timeout: int = 50
    min_progress: float = 0.05
    min_new_area: float = 0.1
    planner_every: int = 5
    inflation_margin: float = 0.04
    wall_clearance: float = 0.35
    wall_cost: float = 6.0
    lookahead: float = 0.3
    goal_tolerance: float = 0.15
    rotate_threshold: float = 0.8
    blacklist_radius: float = 0.3
    heading_gain: float = 2.5
    linear_speed: float | None = None  # default: the robot's max_linear
    angular_speed: float | None = None  # default: the robot's max_angular


@dataclass
class Frontier:
    """One frontier region: its cells ``(rows, cols)`` and size in metres (cells x res)."""

    rows: np.ndarray
    cols: np.ndarray
    size_m: float


def frontier_mask(ternary: np.ndarray) -> np.ndarray:
    """Known-free cells with at least one unknown 4-neighbour."""
    unknown = ternary == UNKNOWN
    return (ternary == FREE) & ndimage.binary_dilation(unknown, structure=_FOUR)


def find_frontiers(ternary: np.ndarray, resolution: float, min_size: float) -> list[Frontier]:
    """Frontier regions (8-connected) of at least ``min_size`` metres, largest first."""
    labels, n = ndimage.label(frontier_mask(ternary), structure=_EIGHT)
    if n == 0:
        return []
    rows, cols = np.nonzero(labels)
    ids = labels[rows, cols]
    order = np.argsort(ids, kind="stable")
    rows, cols, ids = rows[order], cols[order], ids[order]
    bounds = np.searchsorted(ids, np.arange(1, n + 2))
    regions = []
    for k in range(n):
        r, c = rows[bounds[k] : bounds[k + 1]], cols[bounds[k] : bounds[k + 1]]
        size = len(r) * resolution
        if size >= min_size:
            regions.append(Frontier(r, c, size))
    return sorted(regions, key=lambda f: -f.size_m)


def traversal_costs(
    ternary: np.ndarray, resolution: float, lethal: float, clearance: float, wall_cost: float
) -> tuple[np.ndarray, np.ndarray]:
    """Per-cell step costs for the planner and the distance to the nearest wall (m).

    Cells that are not known-free, or closer than ``lethal`` to an occupied cell, cost
    ``inf``; a free cell at distance ``d < clearance`` costs ``1 + wall_cost * (1 - d /
    clearance)``, others 1.
    """
    dist = ndimage.distance_transform_edt(ternary != OCCUPIED) * resolution
    cost = 1.0 + wall_cost * np.clip(1.0 - dist / clearance, 0.0, None)
    cost[(ternary != FREE) | (dist < lethal)] = np.inf
    return cost, dist


@dataclass
class Candidates:
    """The goals a decision chooses from, nearest first: each reachable frontier region's
    closest cell ``goals`` (row, col), its path length ``lengths`` (m; ``cells`` in cell
    units) and region size ``sizes`` (m), and the search ``mcp`` whose traceback gives each
    path."""

    goals: list[tuple[int, int]]
    lengths: np.ndarray
    cells: np.ndarray
    sizes: np.ndarray
    mcp: object | None

    def __getstate__(self) -> dict:  # the search does not pickle: a snapshot searches again
        return {**self.__dict__, "mcp": None}


@dataclass
class _Plan:
    goal: tuple[int, int]
    path: np.ndarray  # (k, 2) world xy
    best_distance: float
    last_progress_step: int
    known_cells: int = 0  # of the map when progress was last made


@dataclass
class FrontierExplorer:
    """The frontier policy for a single-robot env that emits ``slam_map``.

    Call it with the env's tensordict; it sets ``action``. ``reset()`` before each episode
    (the evaluation does). Attributes after each call: ``finished`` (no reachable frontier
    left), ``goal_xy`` and ``path_xy`` (for drawing), ``blacklist``.

    Args:
        grid: The map's grid (``plan.grid``).
        robot_radius: Robot radius (m) for inflation.
        max_linear: Largest forward speed (m/s).
        max_angular: Largest turn rate (rad/s).
        params: :class:`FrontierParams`.
    """

    grid: GridSpec
    robot_radius: float
    max_linear: float
    max_angular: float
    params: FrontierParams = field(default_factory=FrontierParams)

    def __post_init__(self) -> None:
        p = self.params
        self.v_max = float(p.linear_speed or self.max_linear)
        self.w_max = float(p.angular_speed or self.max_angular)
        self.reset()

    def reset(self) -> None:
        self.finished = False
        self.blacklist: list[tuple[float, float]] = []
        self.goal_xy: tuple[float, float] | None = None
        self.path_xy = np.zeros((0, 2))
        self._plan: _Plan | None = None
        self._step = self._planned_at = 0

    # ------------------------------------------------------------------ geometry
    def _xy(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        g = self.grid
        return np.stack(
            [
                g.origin_x + (np.asarray(cols) + 0.5) * g.resolution,
                g.origin_y + (np.asarray(rows) + 0.5) * g.resolution,
            ],
            axis=-1,
        )

    def _blacklisted(self, xy: np.ndarray) -> np.ndarray:
        if not self.blacklist:
            return np.zeros(len(xy), dtype=bool)
        bl = np.asarray(self.blacklist)
        d = np.hypot(xy[:, None, 0] - bl[None, :, 0], xy[:, None, 1] - bl[None, :, 1])
        return (d < self.params.blacklist_radius).any(axis=1)

    # ------------------------------------------------------------------ planning
    def candidates(self, ternary: np.ndarray, pose: np.ndarray) -> Candidates | None:
        """The reachable frontier regions, each by its closest reachable cell not near a
        blacklisted goal, nearest first; ``None`` when none is left."""
        from skimage.graph import MCP_Geometric

        p, res = self.params, self.grid.resolution
        cost, _ = traversal_costs(
            ternary, res, self.robot_radius + p.inflation_margin, p.wall_clearance, p.wall_cost
        )
        r0, c0 = self.grid.world_to_cell(float(pose[0]), float(pose[1]))
        h, w = ternary.shape
        r0, c0 = min(max(r0, 0), h - 1), min(max(c0, 0), w - 1)
        # the robot may stand inside the inflated band (or on a cell the map calls unknown):
        # let it leave through a small disc around itself
        rad = int(math.ceil((self.robot_radius + p.inflation_margin) / res)) + 1
        rr, cc = np.ogrid[-rad : rad + 1, -rad : rad + 1]
        disc = (rr**2 + cc**2) <= rad**2
        rs, cs = np.nonzero(disc)
        rs, cs = rs + r0 - rad, cs + c0 - rad
        ok = (rs >= 0) & (rs < h) & (cs >= 0) & (cs < w)
        rs, cs = rs[ok], cs[ok]
        near = ternary[rs, cs] != OCCUPIED
        cost[rs[near], cs[near]] = np.minimum(cost[rs[near], cs[near]], 1.0 + p.wall_cost)
        mcp = MCP_Geometric(cost, fully_connected=True)
        dist, _ = mcp.find_costs([(r0, c0)])
        goals, lengths, sizes = [], [], []
        for region in find_frontiers(ternary, res, p.min_frontier_size):
            d = dist[region.rows, region.cols]
            reachable = np.isfinite(d)
            if not reachable.any():
                continue
            xy = self._xy(region.rows, region.cols)
            reachable &= ~self._blacklisted(xy)
            if not reachable.any():
                continue
            k = int(np.argmin(np.where(reachable, d, np.inf)))
            goals.append((int(region.rows[k]), int(region.cols[k])))
            lengths.append(d[k])
            sizes.append(region.size_m)
        if not goals:
            return None
        order = np.argsort(lengths, kind="stable")
        return Candidates(
            [goals[i] for i in order],
            np.asarray(lengths)[order] * res,
            np.asarray(lengths)[order],
            np.asarray(sizes)[order],
            mcp,
        )

    def choose(self, cands: Candidates) -> int:
        """The explore_lite utility: the candidate of least ``potential_scale * distance -
        gain_scale * size`` (the largest region of equal score)."""
        p = self.params
        score = p.potential_scale * cands.cells * self.grid.resolution - p.gain_scale * cands.sizes
        best = np.flatnonzero(score == score.min())
        return int(best[np.argmax(cands.sizes[best])])

    def commit(self, cands: Candidates, k: int) -> _Plan:
        """Drive to candidate ``k``: its path, keeping the progress clock of the goal it
        replaces when that one was within ``blacklist_radius``."""
        goal = cands.goals[k]
        path = np.asarray(cands.mcp.traceback(goal))
        new = _Plan(goal, self._xy(path[:, 0], path[:, 1]), float(cands.lengths[k]), self._step)
        old = self._plan
        if old is not None:
            moved = math.dist(self._xy(*new.goal), self._xy(*old.goal))
            if moved < self.params.blacklist_radius:  # the same target: keep its progress
                new.best_distance = old.best_distance
                new.last_progress_step = old.last_progress_step
                new.known_cells = old.known_cells
        self._plan, self._planned_at = new, self._step
        return new

    def plan(self, ternary: np.ndarray, pose: np.ndarray) -> _Plan | None:
        """Choose a goal (:meth:`choose`) and drive to it; ``None`` when no reachable
        frontier is left."""
        cands = self.candidates(ternary, pose)
        if cands is None:
            self._plan, self._planned_at = None, self._step
            return None
        return self.commit(cands, self.choose(cands))

    def _path_blocked(self, ternary: np.ndarray) -> bool:
        if self._plan is None or not len(self._plan.path):
            return False
        g = self.grid
        cols = ((self._plan.path[:, 0] - g.origin_x) / g.resolution).astype(int)
        rows = ((self._plan.path[:, 1] - g.origin_y) / g.resolution).astype(int)
        return bool((ternary[rows, cols] == OCCUPIED).any())

    # ------------------------------------------------------------------ control
    def due(self, ternary: np.ndarray, pose: np.ndarray, seen: bool = True) -> bool:
        """Whether to choose a goal again: none yet, it is reached or (with ``seen``) no
        longer a frontier, ``planner_every`` steps have passed, or a newly seen wall blocks
        its path."""
        old = self._plan
        return (
            old is None
            or math.hypot(*(old.path[-1] - (float(pose[0]), float(pose[1]))))
            < self.params.goal_tolerance
            or (seen and not frontier_mask(ternary)[old.goal])
            or self._step - self._planned_at >= self.params.planner_every
            or self._path_blocked(ternary)
        )

    def control(self, ternary: np.ndarray, pose: np.ndarray) -> np.ndarray:
        """One decision: the (v, ω) setpoint for the current map and pose estimate."""
        self._step += 1
        if self.due(ternary, pose):
            self.plan(ternary, pose)
        while self._plan is not None:
            action = self.follow(ternary, pose)
            if action is not None:
                return action
            self.plan(ternary, pose)  # the goal was blacklisted: the next one
        self.finished = True
        self.goal_xy, self.path_xy = None, np.zeros((0, 2))
        return np.zeros(2)

    def drive(
        self, ternary: np.ndarray, pose: np.ndarray, seen: bool = True, first: bool = False
    ) -> np.ndarray | None:
        """One control step towards the committed goal, for a caller that chooses goals
        itself (the decision env); ``None`` when a choice is due (:meth:`due`, with ``seen``)
        or the goal was blacklisted. ``first``: the step right after a choice, taken
        whatever is due."""
        self._step += 1
        if not first and (self._plan is None or self.due(ternary, pose, seen)):
            self._step -= 1
            return None
        return None if self._plan is None else self.follow(ternary, pose)

    def follow(self, ternary: np.ndarray, pose: np.ndarray) -> np.ndarray | None:
        """The setpoint towards the current goal; ``None`` (and the goal blacklisted) when
        for ``progress_timeout`` steps neither the path shrank nor the map grew."""
        p, plan = self.params, self._plan
        x, y, yaw = (float(v) for v in pose)
        remaining = _remaining(plan.path, x, y)
        known = int(np.count_nonzero(ternary != UNKNOWN))
        new_area = (known - plan.known_cells) * self.grid.resolution**2
        # progress: nearer the goal, or new map (a frontier that recedes as the robot drives
        # down a corridor longer than the lidar's range stays "the same" goal)
        if plan.best_distance - remaining >= p.min_progress or new_area >= p.min_new_area:
            plan.best_distance, plan.last_progress_step = remaining, self._step
            plan.known_cells = known
        elif self._step - plan.last_progress_step > p.progress_timeout:
            self.blacklist.append(tuple(self._xy(*plan.goal)))
            self._plan = None
            return None
        self.goal_xy, self.path_xy = tuple(plan.path[-1]), plan.path
        return self._pursue(plan.path, x, y, yaw)

    def _pursue(self, path: np.ndarray, x: float, y: float, yaw: float) -> np.ndarray:
        p = self.params
        d = np.hypot(path[:, 0] - x, path[:, 1] - y)
        nearest = int(np.argmin(d))
        ahead = np.nonzero(d[nearest:] >= p.lookahead)[0]
        tx, ty = path[nearest + ahead[0]] if len(ahead) else path[-1]
        alpha = (math.atan2(ty - y, tx - x) - yaw + math.pi) % (2 * math.pi) - math.pi
        if abs(alpha) > p.rotate_threshold:
            return np.array(
                [0.0, math.copysign(min(self.w_max, p.heading_gain * abs(alpha)), alpha)]
            )
        v = self.v_max * max(math.cos(alpha), 0.0)
        w = float(np.clip(p.heading_gain * alpha, -self.w_max, self.w_max))
        return np.array([v, w])

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        ternary = td.get("slam_map").cpu().numpy()
        pose = td.get("slam_pose").cpu().numpy().astype(np.float64)
        if ternary.ndim != 2:
            raise ValueError("the frontier explorer drives one robot: use an unbatched env")
        action = self.control(ternary, pose.reshape(3))
        td.set("action", torch.as_tensor(action, dtype=torch.float32))
        return td


def _remaining(path: np.ndarray, x: float, y: float) -> float:
    """Path length from the point of ``path`` nearest to (x, y) to its end."""
    if len(path) == 0:
        return 0.0
    d = np.hypot(path[:, 0] - x, path[:, 1] - y)
    k = int(np.argmin(d))
    seg = np.hypot(*np.diff(path[k:], axis=0).T).sum() if len(path) - k > 1 else 0.0
    return float(d[k] + seg)
