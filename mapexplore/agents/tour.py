"""The tour explorer (``algo=completion_tour``): at each decision, a set-cover tour of
viewpoints over the SLAM map and a prediction of what its unknown cells hold, driven to its
first stop by the frontier explorer's planner and pure pursuit.

One decision:

1. **Predicted plan** (:func:`predicted`): the map's known cells and, of its unknown cells,
   those within ``horizon`` m of a known one as the predictor has them: a learned map
   completion (:class:`~mapexplore.agents.completion.Completion`, ``completion=FILE``) or,
   with no file, every unknown cell free. The rest stay unknown.
2. **Viewpoints** (:func:`visibility`): free cells of the predicted plan on a lattice of
   ``spacing`` m with room for the robot, each with the predicted free cells it would see
   (360 rays within the lidar's range, stopped by predicted walls). Those that would show
   at least ``min_gain`` unknown cells and are reachable on the predicted plan are worth a
   trip.
3. **Tour**: a greedy set cover of those viewpoints that sees ``cover`` of the predicted
   unknown free cells they show, visited in the order of the shortest open tour from the
   robot (:func:`open_tour`: Held-Karp up to ``exact`` stops, nearest neighbour and 2-opt
   beyond). The robot drives to its first stop on paths planned over the predicted plan.

The next decision comes on arrival, every ``planner_every`` steps, when a newly seen wall
blocks the path or when the goal no longer shows ``min_gain`` unknown cells. With nothing
predicted left to see, it drives to the nearest frontier; with no frontier left it stops
(``finished``). ``horizon = 0`` is nearest frontier. ``analysis/predicted_plan_route.py``
runs the same choice over the true plan (an oracle of limited reach) to measure what a
better prediction would give.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from types import SimpleNamespace

import numba
import numpy as np
from scipy import ndimage

from mapexplore.agents.frontier import (
    Candidates,
    FrontierExplorer,
    FrontierParams,
    traversal_costs,
)
from mapexplore.slam.grid import FREE, OCCUPIED, UNKNOWN


def visibility(plan, spacing: float, margin: float, sensor_range: float, rays: int = 360,
               where: np.ndarray | None = None):  # fmt: skip
    """Viewpoint cells ``(n, 2)`` on a lattice of ``spacing`` m with clearance ``margin``
    (and within the mask ``where`` when given), and a sparse ``(n, cells)`` matrix of the
    free cells each sees within ``sensor_range`` (rays stop at the first wall cell)."""
    from scipy import sparse

    res, free, wall = plan.grid.resolution, plan.free_mask, plan.wall_mask
    h, w = free.shape
    step = max(1, round(spacing / res))
    ok = free & (plan.clearance >= margin)
    if where is not None:
        ok &= where
    rows, cols = np.nonzero(ok)
    keep = (rows % step == 0) & (cols % step == 0)
    views = np.stack([rows[keep], cols[keep]], axis=1)
    angles = np.linspace(0.0, 2 * math.pi, rays, endpoint=False)
    radii = np.arange(0.0, sensor_range, res / 2) / res  # in cells
    dr = np.sin(angles)[:, None] * radii[None, :]
    dc = np.cos(angles)[:, None] * radii[None, :]
    views = views.astype(np.int64)
    counts, cells = _cast(views, dr, dc, free, wall)
    indptr = np.concatenate([[0], np.cumsum(counts)])
    # each row's cells in the order its rays meet them: products need no sorted indices
    vis = sparse.csr_matrix(
        (np.ones(len(cells), dtype=np.float32), cells, indptr), shape=(len(views), h * w)
    )
    return views, vis


@numba.njit(cache=True, nogil=True)
def _cast(views, dr, dc, free, wall):
    """The free cells each viewpoint sees along the rays ``(dr, dc)`` (cell offsets, ray by
    sample), each cell once, up to the first wall cell of a ray: their counts a viewpoint
    and the cells, viewpoint after viewpoint."""
    h, w = free.shape
    stamp = np.full(h * w, -1, dtype=np.int64)
    counts = np.zeros(len(views), dtype=np.int64)
    seen = np.empty(dr.size, dtype=np.int64)  # one viewpoint's cells
    cells = np.empty(max(1024, 256 * len(views)), dtype=np.int64)
    at = 0
    for i in range(len(views)):
        r0, c0, n = views[i, 0], views[i, 1], 0
        for a in range(dr.shape[0]):
            for k in range(dr.shape[1]):
                r = min(max(int(np.rint(r0 + dr[a, k])), 0), h - 1)
                c = min(max(int(np.rint(c0 + dc[a, k])), 0), w - 1)
                if wall[r, c]:
                    break
                if free[r, c] and stamp[r * w + c] != i:
                    stamp[r * w + c] = i
                    seen[n] = r * w + c
                    n += 1
        if at + n > len(cells):  # grow the buffer
            grown = np.empty(2 * (at + n), dtype=np.int64)
            grown[:at] = cells[:at]
            cells = grown
        cells[at : at + n] = seen[:n]
        counts[i], at = n, at + n
    return counts, cells[:at].copy()


def open_tour(dist: np.ndarray, exact: int = 13, end=None) -> list[int]:
    """The shortest path from point 0 through every other point of the distance matrix
    ``dist`` (Held-Karp; nearest neighbour then 2-opt beyond ``exact`` stops), without 0.
    ``end``: each point's cost of going on from it once the path is done, added to the
    path's length at its last point."""
    if end is not None and len(dist) > 1:
        n = len(dist)
        full = np.zeros((n + 1, n + 1))
        full[:n, :n], full[:n, n], full[n, :n] = dist, end, end
        return _ending(full, exact)
    return _ending(dist, exact, fixed=False)


def _ending(dist: np.ndarray, exact: int, fixed: bool = True) -> list[int]:
    """:func:`open_tour` of ``dist``, its last point last when ``fixed`` (and not returned)."""
    n = len(dist)
    if n <= 1 or (fixed and n == 2):
        return []
    last = n - 1 if fixed else None
    if n <= exact + 1 + int(fixed):
        best = {(1 << (j - 1), j): (dist[0, j], [j]) for j in range(1, n) if j != last}
        for step in range(2, n):
            nxt = {}
            for (mask, j), (cost, path) in best.items():
                for m in range(1, n):
                    if mask & (1 << (m - 1)) or (m == last and step < n - 1):
                        continue
                    key, c = (mask | (1 << (m - 1)), m), cost + dist[j, m]
                    if key not in nxt or c < nxt[key][0]:
                        nxt[key] = (c, [*path, m])
            best = nxt
        path = min(best.values())[1]
        return path[:-1] if fixed else path
    tour, left = [0], set(range(1, n)) - {last}
    while left:
        tour.append(min(left, key=lambda m: dist[tour[-1], m]))
        left.discard(tour[-1])
    if fixed:
        tour.append(last)
    better = True
    while better:
        better = False
        for i in range(1, n - 1):
            for j in range(i + 1, n - int(fixed)):
                a, b, c = tour[i - 1], tour[i], tour[j]
                d = tour[j + 1] if j + 1 < n else None
                old = dist[a, b] + (dist[c, d] if d is not None else 0.0)
                new = dist[a, c] + (dist[b, d] if d is not None else 0.0)
                if new < old - 1e-9:
                    tour[i : j + 1] = tour[i : j + 1][::-1]
                    better = True
    return tour[1:-1] if fixed else tour[1:]


def prune(route: list[int], pair: np.ndarray, sees, covered, need: float,
          keep_first: bool = False) -> list[int]:  # fmt: skip
    """``route`` (point indices from 0, the robot, to the last stop) without the stops the
    drive between the others makes redundant: while some stop can go with what the route
    still sees at least ``need``, the one whose leaving saves the most length goes.

    ``pair`` are the points' distances; ``sees(a, b)`` the viewpoints (rows of ``covered``'s
    matrix) the drive from point ``a`` to point ``b`` passes, the stops' own included at its
    end; ``covered`` a :class:`Coverage` of the target cells. ``need`` is at most what the
    whole route sees; one stop at least stays, and with ``keep_first`` the first."""
    route = list(route)
    legs = [sees(a, b) for a, b in itertools.pairwise(route)]
    for rows in legs:
        covered.add(rows)
    need = min(need, covered.count)
    while len(route) > 2:
        best, saved = None, 1e-9
        for i in range(1 + int(keep_first), len(route)):
            a, b = route[i - 1], route[i]
            c = route[i + 1] if i + 1 < len(route) else None
            gain = pair[a, b] + (pair[b, c] - pair[a, c] if c is not None else 0.0)
            if gain <= saved:
                continue
            gone = legs[i - 1] + (legs[i] if c is not None else [])
            new = sees(a, c) if c is not None else []
            if covered.without(gone, new) >= need:
                best, saved = i, gain
        if best is None:
            break
        i = best
        c = route[i + 1] if i + 1 < len(route) else None
        gone = legs[i - 1] + (legs[i] if c is not None else [])
        new = sees(route[i - 1], c) if c is not None else []
        covered.add(gone, -1)
        covered.add(new)
        legs[i - 1 : i + 1] = [new] if c is not None else []
        del route[i]
    return route


def insert(pair: np.ndarray, order: list[int], new) -> list[int]:
    """``order`` (points from 1, the open route from point 0) with each point of ``new`` in
    turn put where it lengthens the route least (cheapest insertion); ``pair`` the points'
    distances."""
    order = list(order)
    for j in new:
        route = [0, *order]
        cost = [pair[route[i], j] + (pair[j, route[i + 1]] - pair[route[i], route[i + 1]]
                 if i + 1 < len(route) else 0.0) for i in range(len(route))]  # fmt: skip
        order.insert(int(np.argmin(cost)), j)
    return order


def leg_views(mcps, points, where: dict, step: int):
    """``sees(a, b)`` for :func:`prune`: the viewpoints (``where``: a lattice cell's
    viewpoint, the lattice every ``step`` cells) nearest the cells of the path from point
    ``a`` to point ``b`` (``mcps[a]`` has its costs from ``points[a]``), ``b``'s last."""
    memo = {}

    def sees(a: int, b: int) -> list[int]:
        if (a, b) not in memo:
            path = np.asarray(mcps[a].traceback(points[b]))
            lattice = np.rint(path / step).astype(np.int64) * step
            rows = [where.get((int(r), int(c))) for r, c in lattice]
            end = where.get(tuple(int(v) for v in points[b]))
            memo[a, b] = [*dict.fromkeys(k for k in rows if k is not None and k != end),
                          *([end] if end is not None else [])]  # fmt: skip
        return memo[a, b]

    return sees


class Coverage:
    """How many times the rows of a visibility matrix seen so far see each target cell:
    :meth:`add` counts rows in (or out, ``sign=-1``), :attr:`count` the target cells seen,
    :meth:`without` the count with some rows out and others in (left unchanged)."""

    def __init__(self, vis, target: np.ndarray) -> None:
        self.vis, self.target = vis, target.astype(bool)
        self.times = np.zeros(vis.shape[1], dtype=np.int32)

    def _cells(self, rows) -> np.ndarray:
        if not len(rows):
            return np.zeros(0, dtype=np.int64)
        v = self.vis
        return np.concatenate([v.indices[v.indptr[k] : v.indptr[k + 1]] for k in rows])

    def add(self, rows, sign: int = 1) -> None:
        np.add.at(self.times, self._cells(rows), sign)

    @property
    def count(self) -> int:
        return int(np.count_nonzero((self.times > 0) & self.target))

    def without(self, gone, new) -> int:
        out, into = self._cells(gone), self._cells(new)
        np.add.at(self.times, out, -1)
        np.add.at(self.times, into, 1)
        n = self.count
        np.add.at(self.times, into, -1)
        np.add.at(self.times, out, 1)
        return n


def predicted(ternary: np.ndarray, truth, horizon: float, grid):
    """The plan an explorer would plan over: the map's known cells, and its unknown cells
    within ``horizon`` m of a known one as ``truth`` (a plan-like ``free_mask`` and
    ``wall_mask`` in the map's frame) has them. Returns a plan-like namespace (``grid``,
    ``free_mask``, ``wall_mask``, ``clearance``) and its ternary."""
    resolution = grid.resolution
    known = ternary != UNKNOWN
    if math.isinf(horizon):
        near = ~known
    else:
        near = ~known & (ndimage.distance_transform_edt(~known) * resolution <= horizon)
    free = (ternary == FREE) | (near & truth.free_mask)
    wall = (ternary == OCCUPIED) | (near & truth.wall_mask)
    plan = SimpleNamespace(
        grid=grid,
        free_mask=free,
        wall_mask=wall,
        clearance=ndimage.distance_transform_edt(~wall) * resolution,
    )
    out = np.full(ternary.shape, UNKNOWN, dtype=np.int8)
    out[free], out[wall] = FREE, OCCUPIED
    return plan, out


class Viewpoints:
    """Goals that are viewpoints: a frontier explorer's mixin that drives to
    ``views[goal_view]`` and chooses again when the frontier explorer would (arrival,
    ``planner_every`` steps, a blocked path) or when the goal would show fewer than
    ``min_gain`` unknown cells. Needs ``views``, ``vis`` (:func:`visibility`), ``cost`` (the
    traversal costs its paths are planned on) and ``min_gain`` (:meth:`pruned` also
    ``spacing`` and ``grid``); counts ``decisions``."""

    def _open(self, r0: int, c0: int) -> np.ndarray:
        """``cost`` with the cells around ``(r0, c0)`` passable, so that the robot may leave
        the inflated band it may stand in."""
        cost, rad = self.cost.copy(), 3
        near = cost[r0 - rad : r0 + rad + 1, c0 - rad : c0 + rad + 1]
        near[~np.isfinite(near)] = 1.0 + self.params.wall_cost
        return cost

    def lattice(self) -> dict:
        """Each viewpoint's index by its cell."""
        return {(int(r), int(c)): k for k, (r, c) in enumerate(self.views)}

    def pairs(self, points, mcp=None, dist=None):
        """The path lengths between ``points`` (cells; symmetric, 1e9 where there is no
        path) and each point's ``MCP_Geometric``; ``mcp`` and its costs ``dist`` may stand
        in for the first point's."""
        from skimage.graph import MCP_Geometric

        pair, mcps = np.zeros((len(points), len(points))), []
        for i, pt in enumerate(points):
            if i or mcp is None:
                mcp = MCP_Geometric(self._open(*pt), fully_connected=True)
                dist, _ = mcp.find_costs([pt])
            mcps.append(mcp)
            pair[i] = [dist[q] for q in points]
        pair = np.where(np.isfinite(pair), pair, 1e9)
        return np.maximum(pair, pair.T), mcps

    def pruned(self, route, pair, mcps, points, target, need: float, keep_first=False,
               where=None) -> list[int]:  # fmt: skip
        """:func:`prune` of ``route`` over ``points`` (:meth:`pairs`' ``pair`` and ``mcps``),
        the drives seeing the viewpoints of the lattice every ``spacing`` m (``where``:
        :meth:`lattice`), of the ``target`` cells at least ``need``."""
        where = self.lattice() if where is None else where
        step = max(1, round(self.spacing / self.grid.resolution))
        return prune(route, pair, leg_views(mcps, points, where, step),
                     Coverage(self.vis, target), need, keep_first)  # fmt: skip

    def gains(self, ternary: np.ndarray, views=slice(None)) -> np.ndarray:
        """The unknown cells each viewpoint (of ``views``) would see."""
        unknown = (ternary.reshape(-1) == UNKNOWN).astype(np.float32)
        return np.asarray(self.vis[views] @ unknown).reshape(-1)

    def choose(self, cands: Candidates) -> int:
        self.decisions += 1
        return 0

    def due(self, ternary: np.ndarray, pose: np.ndarray, seen: bool = True) -> bool:
        if FrontierExplorer.due(self, ternary, pose, seen=False):
            return True
        return float(self.gains(ternary, [self.goal_view])[0]) < self.min_gain


class TourChoice(Viewpoints):
    """The receding tour (module docstring) as a frontier explorer's mixin: :meth:`setup`
    before an episode; needs ``sensor_range`` (m)."""

    def setup(self, predictor, horizon: float, cover: float, spacing: float, min_gain: int,
              exact: int = 9, keep: bool = False, hold: float = 0.0,
              prune: bool = False, onward: float = 0.0) -> None:  # fmt: skip
        """``predictor`` maps a ternary SLAM map to a plan-like ``free_mask`` and
        ``wall_mask`` on its cells (the unknown cells take those within ``horizon`` m).
        With ``keep`` the tour is kept between decisions; with ``hold`` > 0 the last stop
        stays first while that lengthens the tour by at most ``hold`` of its length
        (:meth:`_first_stop`); with ``prune`` the stops the drive between the others makes
        redundant go (:func:`prune`); with ``onward`` > 0 a tour planned afresh ends where
        going on costs least (:meth:`_onward`)."""
        self.prune, self.onward, self.going_on = bool(prune), float(onward), None
        self.predictor, self.horizon, self.cover = predictor, float(horizon), float(cover)
        self.keep, self.stops, self.hold = bool(keep), [], float(hold)
        self.spacing, self.min_gain, self.exact = float(spacing), int(min_gain), int(exact)
        self.goal_view = self.goal_cell = None

    def candidates(self, ternary: np.ndarray, pose: np.ndarray) -> Candidates | None:
        from skimage.graph import MCP_Geometric

        p, res = self.params, self.grid.resolution
        guess = self.predictor(ternary)
        plan, pred = predicted(ternary, guess, self.horizon, self.grid)
        unknown = ternary == UNKNOWN
        worth = None
        hidden = plan.free_mask & unknown
        if np.count_nonzero(hidden) >= self.min_gain:
            margin = self.robot_radius + p.inflation_margin
            # a viewpoint beyond the lidar's range of every hidden cell would show none
            near = ndimage.distance_transform_edt(~hidden) * res <= self.sensor_range + res
            self.views, self.vis = visibility(plan, self.spacing, margin + 0.02,
                                              self.sensor_range, where=near)  # fmt: skip
            self.cost, _ = traversal_costs(pred, res, margin, p.wall_clearance, p.wall_cost)
            self.going_on = self._onward(pred, guess) if self.onward > 0 else None
            r0, c0 = self.grid.world_to_cell(float(pose[0]), float(pose[1]))
            mcp = MCP_Geometric(self._open(r0, c0), fully_connected=True)
            dist, _ = mcp.find_costs([(r0, c0)])
            d = dist[self.views[:, 0], self.views[:, 1]] * res
            target = (self.vis.sum(axis=0).A1 > 0) & unknown.reshape(-1)
            worth = (self.vis @ target.astype(np.float32) >= self.min_gain) & np.isfinite(d)
            worth &= ~self._blacklisted(self._xy(self.views[:, 0], self.views[:, 1]))
        if worth is None or not worth.any():  # nothing predicted is left to see
            self.goal_view = None
            return FrontierExplorer.candidates(self, ternary, pose)
        area = (np.count_nonzero(ternary == FREE), np.count_nonzero(plan.free_mask))
        k = self._first_stop(target, worth, mcp, dist, (r0, c0), area, d)
        self.goal_view, self.goal_cell = k, (int(self.views[k, 0]), int(self.views[k, 1]))
        goal = (int(self.views[k, 0]), int(self.views[k, 1]))
        return Candidates([goal], np.array([d[k]]), np.array([d[k] / res]),
                          np.array([0.0]), mcp)  # fmt: skip

    def _first_stop(self, target, worth, mcp, dist, start, area, d) -> int:
        """The first stop of the shortest open tour from ``start`` through a greedy set
        cover (of ``worth`` viewpoints) of ``cover`` of the ``target`` cells.

        With ``keep``, the tour covers ``cover`` of the predicted plan's free cells, the
        known ones counted as seen (``area``: known and predicted free cells); the last
        tour's stops that are still worth their trip stay, in their order, and count towards
        it, and the stops it still needs are inserted where each lengthens the tour least.
        Over a plan that no longer changes the tour is the first one, driven to its end.
        When no stop is needed the viewpoint of most unknown cells per metre (plus 1 m) is
        next.

        With ``hold``, the last decision's stop, while still worth its trip and not reached,
        stays first unless the shortest tour through it first is longer than ``1 + hold``
        times the shortest tour. With ``prune``, the tour then loses the stops that the
        drive between the others makes redundant (:func:`prune`; a held stop stays), and
        its first stop is the goal; a kept tour is kept whole, its pruned stops seen on
        the way and dropped then as worth no trip."""

        pool = np.flatnonzero(worth)
        unseen, total = target.astype(np.float32), target.sum()
        where = {}  # a cell's viewpoint, for the stops of the last decision
        if self.keep or self.hold > 0 or self.prune:
            where = self.lattice()
        if self.keep:
            kept = [where[q] for q in self.stops if q in where and worth[where[q]]]
            for k in kept:
                unseen[self.vis[k].indices] = 0.0
            known, free = area
            left = total - (self.cover * free - known)  # unseen cells the cover may leave
        else:
            kept, left = [], (1.0 - self.cover) * total
        vis, added = self.vis[pool], []
        while unseen.sum() > left:
            gain = vis @ unseen
            k = int(np.argmax(gain))
            if gain[k] <= 0:  # the rest is seen from no viewpoint worth its trip
                break
            added.append(int(pool[k]))
            unseen[vis[k].indices] = 0.0
        index = kept + added
        if not index:
            self.stops = []
            gains = np.asarray(self.vis[pool] @ target.astype(np.float32)).reshape(-1)
            return int(pool[np.argmax(gains / (d[pool] + 1.0))])
        held, extra = None, False
        if self.hold > 0 and self.goal_view is not None and not self.keep:
            k = where.get(self.goal_cell)
            if k is not None and worth[k] and d[k] >= self.params.goal_tolerance:
                held, extra = k, k not in index
                if extra:  # a stop of the held tour only
                    index = [*index, k]
        fixed = held is not None  # the first stop stays, pruned or not
        points = [start] + [tuple(self.views[k]) for k in index]
        pair, mcps = self.pairs(points, mcp, dist)
        if kept:
            order = insert(pair, list(range(1, len(kept) + 1)), range(len(kept) + 1, len(points)))
            order, fixed = self._goal_first(order, index, where, d)
        else:
            fresh = pair[:-1, :-1] if extra else pair
            end = None
            if self.going_on is not None:
                end = self.onward * np.array([self.going_on[q] for q in points[: len(fresh)]])
                end = np.where(np.isfinite(end), end, 1e9)
            order = open_tour(fresh, exact=self.exact, end=end)
        if held is not None:
            order = self._hold(pair, order, index.index(held) + 1)
        first = order[0]
        if self.prune:
            route = self.pruned([0, *order], pair, mcps, points, target, total - left, fixed,
                                where)  # fmt: skip
            first, order = route[1], order if self.keep else route[1:]  # a kept tour stays whole
        self.stops = [tuple(int(v) for v in self.views[index[i - 1]]) for i in order]
        return int(index[first - 1])

    def _onward(self, pred: np.ndarray, guess):
        """Each cell's path cost (the tour's units) to the nearest cell of the planned-over
        plan beside one that ``guess`` (the predictor's whole map) calls free beyond it:
        where exploring goes on after the tour. None when it calls none free there."""
        from skimage.graph import MCP_Geometric

        beyond = (pred == UNKNOWN) & guess.free_mask
        edge = ndimage.binary_dilation(beyond, iterations=2) & np.isfinite(self.cost)
        if not edge.any():
            return None
        mcp = MCP_Geometric(self.cost, fully_connected=True)
        dist, _ = mcp.find_costs(list(zip(*np.nonzero(edge), strict=True)))
        return dist

    def _goal_first(self, order: list[int], index: list[int], where: dict, d):
        """A pruned kept tour's ``order`` with the last decision's goal first while it is
        kept and not reached: the drive to it sees what pruning counted on, so a stop it
        passed by is no cause to turn back. Also whether it is first."""
        k = where.get(self.goal_cell) if self.prune and self.goal_view is not None else None
        if k is None or k not in index or d[k] < self.params.goal_tolerance:
            return order, False
        j = index.index(k) + 1
        return [j, *(o for o in order if o != j)], True

    def _hold(self, pair: np.ndarray, order: list[int], h: int) -> list[int]:
        """``order``, or the shortest tour through its stops with stop ``h`` first when that
        is at most ``1 + hold`` times as long (``pair``: distances, 0 the robot)."""
        if order[0] == h:
            return order
        rest = [h] + [j for j in order if j != h]
        sub = pair[np.ix_(rest, rest)]
        then = [rest[i] for i in open_tour(sub, exact=self.exact)]
        held = [h, *then]

        def length(route):
            return float(sum(pair[a, b] for a, b in zip([0, *route][:-1], route, strict=True)))

        return held if length(held) <= (1.0 + self.hold) * length(order) else order

    def due(self, ternary: np.ndarray, pose: np.ndarray, seen: bool = True) -> bool:
        if self.goal_view is None:  # driving to a frontier
            return FrontierExplorer.due(self, ternary, pose, seen=True)
        return Viewpoints.due(self, ternary, pose, seen)


@dataclass
class TourParams(FrontierParams):
    """Knobs of the tour explorer (``conf/algo/completion_tour.yaml``): the frontier
    explorer's (its planner, pursuit and blacklist; ``planner_every`` steps between
    decisions) and the tour's.

    ``completion``: a map completion's file (``analysis/map_completion.py fit``); empty:
    every unknown cell within ``horizon`` is taken as free. ``horizon`` (m): how far beyond
    the known cells the prediction is planned over. ``cover``: the share of predicted
    unknown free cells a tour sees. ``spacing`` (m): the viewpoint lattice. ``min_gain``
    (cells): what a viewpoint must show to be worth a trip. ``exact``: the most stops the
    tour orders exactly (Held-Karp). ``hold``: how much longer (a share of its length) the
    tour may grow by keeping the last stop first; 0 chooses afresh each decision.
    ``prune``: drop the stops that what the drive between the others sees makes redundant.
    ``onward``: a tour planned afresh ends where going on to the prediction beyond
    ``horizon`` costs least, that cost weighed by this (0: anywhere).
    ``wall_weight``: the completion calls a wall where its probability times this is the
    largest (1: the most likely class; :func:`~mapexplore.agents.completion.choose`).
    """

    gain_scale: float = 0.0
    planner_every: int = 15
    completion: str = ""
    horizon: float = 1.0
    cover: float = 0.9
    spacing: float = 0.25
    min_gain: int = 20
    exact: int = 9
    hold: float = 0.0
    prune: bool = False
    wall_weight: float = 1.0
    onward: float = 0.0

    def __post_init__(self) -> None:
        if self.horizon < 0 or not 0.0 < self.cover <= 1.0:
            raise ValueError("horizon must be ≥ 0 and cover in (0, 1]")
        if self.spacing <= 0 or self.min_gain < 1 or self.exact < 1:
            raise ValueError("spacing must be > 0, min_gain and exact at least 1")
        if self.hold < 0 or self.onward < 0 or not self.wall_weight > 0:
            raise ValueError("hold and onward must be ≥ 0, wall_weight > 0")

    def frontier(self) -> FrontierParams:
        """The frontier explorer's share of these parameters."""
        from dataclasses import fields

        return FrontierParams(**{f.name: getattr(self, f.name) for f in fields(FrontierParams)})


class TourExplorer(TourChoice, FrontierExplorer):
    """The tour explorer (module docstring) for a single-robot env that emits ``slam_map``.

    Args:
        grid, robot_radius, max_linear, max_angular: :class:`FrontierExplorer`'s.
        params: :class:`TourParams`.
        predictor: What the unknown cells hold (``ternary -> free_mask, wall_mask``).
        sensor_range: The lidar's range (m).
    """

    def __init__(self, grid, robot_radius: float, max_linear: float, max_angular: float,
                 params: TourParams, predictor, sensor_range: float) -> None:  # fmt: skip
        self.sensor_range = float(sensor_range)
        self.setup(predictor, params.horizon, params.cover, params.spacing, params.min_gain,
                   params.exact, hold=params.hold, prune=params.prune,
                   onward=params.onward)  # fmt: skip
        super().__init__(grid, robot_radius, max_linear, max_angular, params.frontier())

    def reset(self) -> None:
        super().reset()
        self.stops, self.goal_view, self.goal_cell, self.decisions = [], None, None, 0
