"""Tours over a predicted plan, planned again at every decision: over the SLAM map and,
within ``horizon`` metres of what it knows, the true plan, unknown cells taken as free, or
a learned map completion's prediction.

    python analysis/predicted_plan_route.py --family rooms --count 20 --horizon 0.5,1,2 \
        --predictors truth,optimistic,completion --completion FILE \
        --out analysis/results/explorer/predicted_plan_route [--set env.lidar.max_range=2]

A known-plan tour (``analysis/known_plan_route.py``) plans one route over the whole plan at
the start. An explorer of the partial map can only plan over what it knows and what it
predicts of the rest. At each decision the predicted plan here is the SLAM map's known
cells and, of its unknown cells, those within ``horizon`` m of a known cell as the
predictor has them (the rest stay unknown). Predictors (``--predictors``):

* ``truth``: the true plan, a perfect predictor of limited reach; it sees the unseen plan,
  which no explorer can.
* ``optimistic``: every unknown cell free, the predictor that knows nothing.
* ``completion``: a learned map completion (``analysis/map_completion.py``, ``--completion``).

The explorer then takes the first stop of a tour over that plan: a greedy set cover of
viewpoints that sees a share ``--cover`` of the predicted plan's free cells the map does
not know, in the order of the shortest open tour from the robot. Paths are planned on the
predicted plan; a newly seen wall on the path, arrival, ``planner_every`` steps or a goal
that no longer shows ``--min-gain`` unknown cells bring the next decision. With nothing
left to cover it takes the nearest frontier; at ``horizon = 0`` it is nearest frontier.

The protocol is the known-plan routes' (the benchmark's sensor and T, the first start, one
episode, the first ``count`` plans of the ``val`` split, nearest frontier run beside them).
Writes ``episodes.csv`` (one row per route and plan: success, path, decisions, seconds),
``ratios.png`` and ``README.md``; ``--resume`` runs only the rows it lacks.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
from scipy import ndimage

sys.path.insert(0, str(Path(__file__).resolve().parent))
from hand_scores import paired_ratio
from known_plan_route import KnownPlan, episodes, figure, open_tour, visibility
from rollout_bound import add_output_args, add_set_arg, hold_protocol, output

from mapexplore.agents.frontier import Candidates, FrontierExplorer, traversal_costs
from mapexplore.slam.grid import FREE, OCCUPIED, UNKNOWN


def predicted(ternary: np.ndarray, truth, horizon: float, grid):
    """The plan an explorer would plan over: the map's known cells, and its unknown cells
    within ``horizon`` m of a known one as ``truth`` (a plan in the map's frame) has them.
    Returns a plan-like namespace (``grid``, ``free_mask``, ``wall_mask``, ``clearance``)
    and its ternary."""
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


class PredictedTour(KnownPlan):
    """The receding tour over the predicted plan (module docstring): ``setup`` with the true
    plan in the map's frame, the horizon (m), the cover, the viewpoint spacing (m) and
    ``min_gain`` (cells) before the episode."""

    def setup(self, plan, horizon: float, cover: float, spacing: float, min_gain: int,
              exact: int = 9, completion=None, keep: bool = False) -> None:  # fmt: skip
        """``completion`` (a :class:`~map_completion.Completion`), when given, stands in
        for ``plan``: the unknown cells take its prediction from the map of the moment.
        With ``keep`` the tour is kept between decisions (:meth:`_first_stop`)."""
        self.truth, self.horizon, self.cover = plan, float(horizon), float(cover)
        self.completion, self.keep, self.stops = completion, bool(keep), []
        self.spacing, self.min_gain, self.exact = float(spacing), int(min_gain), int(exact)
        self.goal_view = None

    def candidates(self, ternary: np.ndarray, pose: np.ndarray) -> Candidates | None:
        from skimage.graph import MCP_Geometric

        p, res = self.params, self.grid.resolution
        truth = self.truth if self.completion is None else self.completion(ternary)
        plan, pred = predicted(ternary, truth, self.horizon, self.grid)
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
        k = self._first_stop(target, worth, dist, (r0, c0), area, d)
        self.goal_view = k
        goal = (int(self.views[k, 0]), int(self.views[k, 1]))
        return Candidates([goal], np.array([d[k]]), np.array([d[k] / res]),
                          np.array([0.0]), mcp)  # fmt: skip

    def _first_stop(self, target, worth, dist, start, area, d) -> int:
        """The first stop of the shortest open tour from ``start`` through a greedy set
        cover (of ``worth`` viewpoints) of ``cover`` of the ``target`` cells.

        With ``keep``, the tour covers ``cover`` of the predicted plan's free cells, the
        known ones counted as seen (``area``: known and predicted free cells), as the
        known-plan tour does; the last tour's stops that are still worth their trip stay, in
        their order, and count towards it, and the stops it still needs are inserted where
        each lengthens the tour least. Over a plan that no longer changes (the whole true
        plan) the tour is the first one, driven to its end. When no stop is needed the
        viewpoint of most unknown cells per metre (plus 1 m) is next, as there."""
        from skimage.graph import MCP_Geometric

        pool = np.flatnonzero(worth)
        unseen, total = target.astype(np.float32), target.sum()
        if self.keep:
            where = {(int(r), int(c)): k for k, (r, c) in enumerate(self.views)}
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
        points = [start] + [tuple(self.views[k]) for k in index]
        pair = np.zeros((len(points), len(points)))
        pair[0] = [dist[q] for q in points]
        for i, pt in enumerate(points[1:], start=1):
            costs, _ = MCP_Geometric(self._open(*pt), fully_connected=True).find_costs([pt])
            pair[i] = [costs[q] for q in points]
        pair = np.where(np.isfinite(pair), pair, 1e9)
        pair = np.maximum(pair, pair.T)
        if kept:
            order = list(range(1, len(kept) + 1))
            for j in range(len(kept) + 1, len(points)):  # cheapest insertion
                route = [0, *order]
                cost = [pair[route[i], j] + (pair[j, route[i + 1]] - pair[route[i], route[i + 1]]
                         if i + 1 < len(route) else 0.0) for i in range(len(route))]  # fmt: skip
                order.insert(int(np.argmin(cost)), j)
        else:
            order = open_tour(pair, exact=self.exact)
        self.stops = [tuple(int(v) for v in self.views[index[i - 1]]) for i in order]
        return int(index[order[0] - 1])

    def due(self, ternary: np.ndarray, pose: np.ndarray, seen: bool = True) -> bool:
        if self.goal_view is None:  # driving to a frontier
            return FrontierExplorer.due(self, ternary, pose, seen=True)
        return KnownPlan.due(self, ternary, pose, seen)


class Optimistic:
    """The predictor that knows nothing: every unknown cell is free."""

    def __call__(self, ternary: np.ndarray) -> SimpleNamespace:
        return SimpleNamespace(free_mask=np.ones(ternary.shape, dtype=bool),
                               wall_mask=np.zeros(ternary.shape, dtype=bool))  # fmt: skip


#: The route prefix of each predictor, in the page's order.
PREFIX = {"truth": "", "optimistic": "optimistic, ", "completion": "completion, "}
#: The route suffix of tours kept between decisions.
KEPT = ", kept"


def run(family: str, count: int, horizons, cover: float, spacing: float, min_gain: int,
        out=None, done=None, overrides=(), predictors=("truth",), completion=None,
        keep: bool = False):  # fmt: skip
    """The episodes: on each plan nearest frontier, then a receding tour per predictor and
    horizon: over the true plan (``truth``), over unknown cells taken as free
    (``optimistic``), or over the prediction of ``completion`` (a file of
    ``map_completion.py fit``). Each row is written to ``out`` as soon as it is made, and
    the ``(route, plan)`` rows of ``done`` are kept, not run again. With ``keep`` the tours
    are kept between decisions (routes named ``..., kept``)."""
    from map_completion import Completion

    from mapexplore.floorplan.sources import open_source

    def prepare(explorer, plan_name, td, args) -> None:
        horizon, model = args
        explorer.__class__ = PredictedTour
        truth = open_source(plan_name).plan.in_frame(explorer.grid)
        explorer.setup(truth, horizon, cover, spacing, min_gain, completion=model, keep=keep)

    made = {
        "truth": lambda: None,
        "optimistic": Optimistic,
        "completion": lambda: Completion(completion),
    }
    routes = [("nearest", None)]
    for name in predictors:
        model = made[name]()
        prefix = PREFIX[name]
        if name == "completion":  # the file's name tells one fit from another
            prefix = f"completion {Path(completion).stem}, "
        routes += [(f"{prefix}horizon={h:g}{KEPT if keep else ''}", (h, model))
                   for h in horizons]  # fmt: skip
    return episodes(family, count, routes, prepare, overrides, out, done)


def order(route: str) -> tuple[bool, int, float]:
    """Tours planned afresh first, then kept ones; over the true plan, then the optimistic
    ones, then the completion's; by horizon."""
    kept = route.endswith(KEPT)
    route = route.removesuffix(KEPT)
    prefix, horizon = route.rsplit("horizon=", 1)
    kind = 2 if prefix.startswith("completion") else list(PREFIX.values()).index(prefix)
    return kept, kind, float(horizon)


def label(route: str) -> str:
    """The route's name with its horizon's unit: ``optimistic, horizon=1 m, kept``."""
    kept = route.endswith(KEPT)
    return f"{route.removesuffix(KEPT)} m{KEPT if kept else ''}"


def tour_groups(episodes: pd.DataFrame) -> list[tuple[str, pd.DataFrame]]:
    """Each tour route's rows by plan, in :func:`order`."""
    tours = episodes[episodes["route"] != "nearest"]
    return [(r, tours[tours["route"] == r].set_index("floorplan"))
            for r in sorted(tours["route"].unique(), key=order)]  # fmt: skip


def page(episodes: pd.DataFrame, family: str, cover: float, spacing: float, min_gain: int,
         overrides=()) -> str:  # fmt: skip
    ref = episodes[episodes["route"] == "nearest"].set_index("floorplan")
    changed = f" The benchmark's config changed by `{' '.join(overrides)}`." if overrides else ""
    lines = [
        f"# Receding tours over a predicted `{family}` plan",
        "",
        "Made by `analysis/predicted_plan_route.py` (its docstring has the protocol): one",
        "episode per plan and route, the first plans of the val split, intervals over plans",
        "(paired bootstrap, 95 %). The predicted plan is the SLAM map and, within `horizon` m",
        "of its known cells, the predictor's: the true plan (no prefix), every unknown cell",
        "free (`optimistic`) or the learned map completion's (`completion`). Tours cover",
        f"{cover:g} of the predicted unknown free cells; viewpoints every {spacing:g} m, kept",
        f"while they show {min_gain} unknown cells.",
        f"Nearest frontier reached C on {int(ref['success'].sum())}/{len(ref)}.{changed}",
        "",
        "| route | plans | at C | path / nearest frontier's (95 % CI) | decisions |",
        "| --- | --- | --- | --- | --- |",
    ]
    for route, t in tour_groups(episodes):
        r, lo, hi = paired_ratio(t, ref)
        at_c = int(t["success"].sum())
        lines.append(
            f"| {label(route)} | {len(t)} | {at_c}/{len(t)} | {r:.3f} ({lo:.3f}–{hi:.3f}) "
            f"| {t['decisions'].mean():.0f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--family", default="rooms")
    parser.add_argument("--count", type=int, default=10)
    parser.add_argument("--horizon", default="1,2,4,inf", help="reaches in m, comma-separated")
    parser.add_argument("--cover", type=float, default=0.9)
    parser.add_argument("--spacing", type=float, default=0.25)
    parser.add_argument("--min-gain", type=int, default=20)
    parser.add_argument("--keep", action="store_true",
                        help="keep each tour between decisions, adding stops it needs")  # fmt: skip
    parser.add_argument("--predictors", default="truth",
                        help=f"comma-separated, of {', '.join(PREFIX)}")  # fmt: skip
    parser.add_argument("--completion", type=Path, default=None,
                        help="the completion predictor's file (map_completion.py fit); its "
                        "routes are named by the file's stem")  # fmt: skip
    add_set_arg(parser)
    add_output_args(parser)
    args = parser.parse_args(argv)
    try:
        horizons = [float(v) for v in args.horizon.split(",") if v]
    except ValueError:
        parser.error(f"--horizon: comma-separated metres or inf, not {args.horizon!r}")
    if any(h < 0 for h in horizons) or not 0.0 < args.cover <= 1.0:
        parser.error("--horizon must be ≥ 0 and --cover in (0, 1]")
    predictors = [v for v in args.predictors.split(",") if v]
    if not set(predictors) <= set(PREFIX):
        parser.error(f"--predictors: of {', '.join(PREFIX)}, not {args.predictors!r}")
    if "completion" in predictors and (args.completion is None or not args.completion.is_file()):
        parser.error("the completion predictor needs --completion FILE (map_completion.py fit)")
    out, done = output(parser, args)
    hold_protocol(parser, out, args.set, done is not None or args.page_only,
                  writes=not args.page_only)  # fmt: skip
    if not args.page_only:
        run(args.family, args.count, horizons, args.cover, args.spacing, args.min_gain,
            out / "episodes.csv", done, args.set, predictors, args.completion,
            args.keep)  # fmt: skip
    episodes = pd.read_csv(out / "episodes.csv")
    text = page(episodes, args.family, args.cover, args.spacing, args.min_gain, args.set)
    figure(episodes, args.family, out / "ratios.png", args.set, tour_groups(episodes),
           "receding tours")  # fmt: skip
    text += "\n![each plan's ratio, and the ratio of sums with its interval](ratios.png)\n"
    (out / "README.md").write_text(text)


if __name__ == "__main__":
    main()
