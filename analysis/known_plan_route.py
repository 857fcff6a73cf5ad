"""How short a route to C is when the whole plan is known in advance: explorers that plan
on the true plan, against nearest frontier, in the same simulator.

    python analysis/known_plan_route.py --family rooms --count 20 \
        --out analysis/results/explorer/known_plan_route

The known-plan explorers choose among viewpoints, not frontiers: free cells on a lattice
(``--spacing`` m) with room for the robot, each with the plan's free cells it sees within
the lidar's range (360 rays cast on the true walls). A viewpoint's gain is the number of
those cells the SLAM map does not know yet. They drive with the frontier explorer's
planner and pure pursuit, on paths planned on the true plan, and choose again on arrival,
every ``planner_every`` steps, or when the goal's gain falls below ``--min-gain`` cells.

* ``lam=L`` (greedy): the viewpoint of the highest ``gain / (path + L)``.
* ``tour=F``: a greedy set cover of viewpoints that sees a share ``F`` of the free cells,
  visited in the order of the shortest open tour from the start (Held-Karp up to 13 stops,
  nearest neighbour and 2-opt beyond); stops that no longer show ``--min-gain`` cells are
  skipped, and greedy (``L = 1``) takes over if the tour ends short of C.
* ``tour=F, pruned``: that tour without the stops that the drive between the others
  makes redundant: while what the route sees — its stops and the viewpoints its planned
  paths pass — stays at least ``F``, the stop whose leaving saves the most length goes.

They see the unseen plan, which no explorer can. Each is a route a planner with the plan
in hand can drive, so the shortest of them a plan shows at least how much a choice of
goals can save there; a better planner may find shorter ones.

The protocol is the rollout bound's (``analysis/rollout_bound.py``): the unseen-plans
benchmark's sensor and T, the first start, one episode, the first ``count`` plans of the
family's ``val`` split, nearest frontier run beside them in the same script. Writes
``episodes.csv`` (one row per route and plan), ``ratios.png`` and ``README.md`` (each
route's path over nearest frontier's, and the shortest route's a plan, with paired
bootstrap 95 % intervals).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from hand_scores import paired_ratio
from rollout_bound import (
    Scripted,
    add_output_args,
    add_set_arg,
    config,
    drive,
    hold_protocol,
    make,
    output,
)

from mapexplore.agents.frontier import Candidates, traversal_costs
from mapexplore.agents.tour import Viewpoints, open_tour, visibility
from mapexplore.slam.grid import FREE, OCCUPIED, UNKNOWN


class KnownPlan(Viewpoints, Scripted):
    """The known-plan explorer (module docstring): set ``plan``, ``lam``, ``spacing`` and
    ``min_gain`` (cells) before the episode."""

    def setup(self, plan, lam: float, spacing: float, min_gain: int) -> None:
        p, self.tour = self.params, None
        self.lam, self.min_gain, self.spacing = float(lam), int(min_gain), float(spacing)
        self.views, self.vis = visibility(
            plan, spacing, self.robot_radius + p.inflation_margin + 0.02, self.sensor_range
        )
        truth = np.where(plan.free_mask, FREE, UNKNOWN).astype(np.int8)
        truth[plan.wall_mask] = OCCUPIED
        self.cost, _ = traversal_costs(
            truth, self.grid.resolution, self.robot_radius + p.inflation_margin,
            p.wall_clearance, p.wall_cost,
        )  # fmt: skip

    def plan_tour(self, start_xy, cover: float, pruned: bool = False) -> None:
        """Switch to the tour route: a greedy set cover of viewpoints that sees ``cover``
        of the free cells, in the order of the shortest open tour from ``start_xy``; with
        ``pruned``, without the stops that what the drive between the others sees makes
        redundant (:func:`~mapexplore.agents.tour.prune`)."""

        seen = np.zeros(self.vis.shape[1], dtype=np.float32)
        total, chosen = self.vis.sum(axis=0).A1 > 0, []
        while seen[total].mean() < cover:
            k = int(np.argmax(self.vis @ (1.0 - seen)))
            chosen.append(k)
            seen = np.maximum(seen, self.vis[k].toarray().reshape(-1))
        r0, c0 = self.grid.world_to_cell(*start_xy)
        points = [(r0, c0)] + [tuple(int(v) for v in self.views[k]) for k in chosen]
        dist, mcps = self.pairs(points)
        order = open_tour(dist)
        if pruned:
            order = self.pruned([0, *order], dist, mcps, points, total, cover * total.sum())[1:]
        self.tour = [chosen[i - 1] for i in order]

    def candidates(self, ternary: np.ndarray, pose: np.ndarray) -> Candidates | None:
        from skimage.graph import MCP_Geometric

        gain = self.gains(ternary)
        worth = gain >= self.min_gain
        if not worth.any():
            return None
        r0, c0 = self.grid.world_to_cell(float(pose[0]), float(pose[1]))
        mcp = MCP_Geometric(self._open(r0, c0), fully_connected=True)
        dist, _ = mcp.find_costs([(r0, c0)])
        d = dist[self.views[:, 0], self.views[:, 1]] * self.grid.resolution
        worth &= np.isfinite(d) & ~self._blacklisted(self._xy(self.views[:, 0], self.views[:, 1]))
        if not worth.any():
            return None
        if self.tour is not None:  # the next stop of the tour that still shows enough
            while self.tour and not worth[self.tour[0]]:
                self.tour.pop(0)
            if not self.tour:
                self.tour = None  # the tour is done short of C: greedy from here
        if self.tour is not None:
            k = self.tour[0]
        else:
            k = int(np.argmax(np.where(worth, gain / (d + self.lam), -np.inf)))
        self.goal_view = k
        goal = (int(self.views[k, 0]), int(self.views[k, 1]))
        return Candidates([goal], np.array([d[k]]), np.array([d[k] / self.grid.resolution]),
                          np.array([gain[k]]), mcp)  # fmt: skip


def episodes(family: str, count: int, routes, prepare, overrides=(), out=None,
             done=None) -> pd.DataFrame:  # fmt: skip
    """On each of the first ``count`` val plans, one episode a route of ``routes`` (``(name,
    args)``; ``args`` is ``None`` for nearest frontier): ``prepare(explorer, plan, td,
    args)`` makes the nearest-frontier explorer the route's after the env's reset. Each row
    is written to ``out`` as soon as it is made, and the ``(route, plan)`` rows of ``done``
    are kept, not run again. ``overrides`` change the benchmark's config."""
    import time

    from torchrl.envs.utils import ExplorationType, set_exploration_type

    torch.set_num_threads(1)
    cfg, params = config(overrides)
    rows = [] if done is None else done.to_dict("records")
    have = {(str(r["route"]), r["floorplan"]) for r in rows}
    for i in range(count):
        plan_name = f"gen:{family}/val/{i}"
        for route, args in routes:
            if (route, plan_name) in have:
                continue
            env, explorer, steps = make(cfg, params, plan_name)
            td = env.reset()
            if args is not None:
                prepare(explorer, plan_name, td, args)
            start = time.perf_counter()
            with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
                explorer.reset()
                success, path = drive(env, explorer, td, steps)
            rows.append({"route": route, "floorplan": plan_name, "success": int(success),
                         "path_m": round(path, 4), "decisions": explorer.decisions,
                         "wall_s": round(time.perf_counter() - start, 1)})  # fmt: skip
            print(rows[-1], flush=True)
            if out is not None:
                pd.DataFrame(rows).to_csv(out, index=False)
    return pd.DataFrame(rows)


def run(family: str, count: int, lams, covers, spacing: float, min_gain: int, out=None,
        done=None, overrides=(), pruned=()):  # fmt: skip
    """The episodes (:func:`episodes`): on each plan nearest frontier, then a greedy route
    per ``lams``, a tour per ``covers`` and a pruned tour per ``pruned`` (greedy after the
    tours)."""
    from mapexplore.floorplan.sources import open_source

    def prepare(explorer, plan_name, td, args) -> None:
        lam, cover, cut = args
        explorer.__class__ = KnownPlan
        explorer.setup(open_source(plan_name).plan.in_frame(explorer.grid), lam, spacing,
                       min_gain)  # fmt: skip
        if cover is not None:
            explorer.plan_tour(td.get("slam_pose")[:2].tolist(), cover, cut)

    routes = [("nearest", None)]
    routes += [(f"lam={lam:g}", (lam, None, False)) for lam in lams]
    routes += [(f"tour={c:g}", (1.0, c, False)) for c in covers]
    routes += [(f"tour={c:g}, pruned", (1.0, c, True)) for c in pruned]
    return episodes(family, count, routes, prepare, overrides, out, done)


def shortest(episodes: pd.DataFrame) -> pd.DataFrame:
    """Per plan, the known-plan route of shortest path among those at C."""
    known = episodes[(episodes["route"] != "nearest") & (episodes["success"] == 1)]
    return known.loc[known.groupby("floorplan")["path_m"].idxmin()].set_index("floorplan")


def routes(episodes: pd.DataFrame) -> list[tuple[str, pd.DataFrame]]:
    """Each known-plan route's rows by plan, then the shortest of them a plan."""
    known = episodes[episodes["route"] != "nearest"]
    groups = [(r, t.set_index("floorplan")) for r, t in known.groupby("route")]
    return [*groups, ("shortest of these a plan", shortest(episodes))]


def page(episodes: pd.DataFrame, family: str, spacing: float, min_gain: int,
         overrides=()) -> str:  # fmt: skip
    ref = episodes[episodes["route"] == "nearest"].set_index("floorplan")
    changed = (
        f"\nThe benchmark's config changed by `{' '.join(overrides)}`, for every route."
        if overrides
        else ""
    )
    lines = [
        f"# Known-plan routes on `{family}` val plans",
        "",
        "Made by `analysis/known_plan_route.py` (see its docstring for the protocol); one",
        "episode per plan and route, the first plans of the split in order, so each interval",
        f"is over plans. Viewpoints every {spacing:g} m; a goal is kept while it would show",
        f"at least {min_gain} unknown cells. Nearest frontier reached C on "
        f"{int(ref['success'].sum())}/{len(ref)}.{changed}",
        "",
        "| route | plans | at C | path / nearest frontier's (95 % CI) |",
        "| --- | --- | --- | --- |",
    ]
    for route, t in routes(episodes):
        at_c = t[t["success"] == 1]
        r, lo, hi = paired_ratio(t, ref)
        lines.append(f"| {route} | {len(t)} | {len(at_c)}/{len(t)} | {r:.3f} ({lo:.3f}–{hi:.3f}) |")
    return "\n".join(lines) + "\n"


def figure(episodes: pd.DataFrame, family: str, path: Path, overrides=(), groups=None,
           title: str = "known-plan routes") -> None:  # fmt: skip
    """Each route's path over nearest frontier's, plan by plan (plans at C on both), with
    the ratio of the sums the page gives as a bar; ``groups`` (label, rows by plan) default
    to :func:`routes`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ref = episodes[episodes["route"] == "nearest"].set_index("floorplan")
    groups = routes(episodes) if groups is None else groups
    fig, ax = plt.subplots(figsize=(max(4.0, 1.0 + 0.8 * len(groups)), 3.6))
    for i, (_, t) in enumerate(groups):
        both = t.index[(t["success"] == 1) & (ref.loc[t.index, "success"] == 1)]
        ratio = t.loc[both, "path_m"] / ref.loc[both, "path_m"]
        jitter = np.linspace(-0.2, 0.2, len(ratio)) if len(ratio) > 1 else [0.0]
        ax.scatter(i + np.asarray(jitter), ratio, s=12, alpha=0.7)
        r, lo, hi = paired_ratio(t, ref)
        ax.errorbar(i, r, yerr=[[r - lo], [hi - r]], fmt="_", color="black", ms=20, capsize=4)
    ax.axhline(1.0, color="grey", lw=0.8)
    ax.axhline(0.9, color="grey", lw=0.8, ls="--")
    ax.set_xlim(-0.6, len(groups) - 0.4)
    labels = [g[0].replace(" of these a plan", "") for g in groups]
    ax.set_xticks(range(len(groups)), labels, rotation=30, ha="right")
    ax.set_ylabel("path / nearest frontier's")
    changed = f"\n{' '.join(overrides)}" if overrides else ""
    ax.set_title(f"{title} on {family} val plans{changed}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--family", default="rooms")
    parser.add_argument("--count", type=int, default=20)
    parser.add_argument(
        "--lam", default="0.25,0.5,1,2,4,8", help="the greedy routes' lam (m, comma-separated)"
    )
    parser.add_argument(
        "--tour", default="0.85,0.9,0.95", help="the tours' cover (comma-separated)"
    )
    parser.add_argument(
        "--pruned", default="", help="the pruned tours' cover (comma-separated; none by default)"
    )
    parser.add_argument("--spacing", type=float, default=0.25)
    parser.add_argument("--min-gain", type=int, default=20)
    add_set_arg(parser)
    add_output_args(parser)
    args = parser.parse_args(argv)
    lams = [float(v) for v in args.lam.split(",")] if args.lam else []
    covers = [float(v) for v in args.tour.split(",")] if args.tour else []
    pruned = [float(v) for v in args.pruned.split(",")] if args.pruned else []
    out, done = output(parser, args)
    reads = done is not None or args.page_only
    hold_protocol(parser, out, args.set, reads, writes=not args.page_only)
    if not args.page_only:
        csv = out / "episodes.csv"
        run(args.family, args.count, lams, covers, args.spacing, args.min_gain, csv, done,
            args.set, pruned)  # fmt: skip
    episodes = pd.read_csv(out / "episodes.csv")
    page_text = page(episodes, args.family, args.spacing, args.min_gain, args.set)
    figure(episodes, args.family, out / "ratios.png", args.set)
    page_text += "\n![each plan's ratio, and the ratio of sums with its interval](ratios.png)\n"
    (out / "README.md").write_text(page_text)


if __name__ == "__main__":
    main()
