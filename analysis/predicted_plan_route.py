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
import re
import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))
from hand_scores import paired_ratio
from known_plan_route import episodes, figure
from rollout_bound import Scripted, add_output_args, add_set_arg, hold_protocol, output

from mapexplore.agents.completion import Completion, Optimistic
from mapexplore.agents.tour import TourChoice


class PredictedTour(TourChoice, Scripted):
    """The receding tour (:class:`~mapexplore.agents.tour.TourChoice`) of the scripts'
    explorer: ``setup`` with the true plan in the map's frame, the horizon (m), the cover,
    the viewpoint spacing (m) and ``min_gain`` (cells) before the episode."""

    def setup(self, plan, horizon: float, cover: float, spacing: float, min_gain: int,
              exact: int = 9, completion=None, keep: bool = False,
              hold: float = 0.0, prune: bool = False) -> None:  # fmt: skip
        """``completion`` (a :class:`~mapexplore.agents.completion.Completion` or another
        predictor), when given, stands in for ``plan``: the unknown cells take its
        prediction from the map of the moment. With ``keep`` the tour is kept between
        decisions; ``hold`` and ``prune`` are the entrant's ``algo.hold`` and
        ``algo.prune``."""
        predictor = completion if completion is not None else (lambda ternary: plan)
        TourChoice.setup(self, predictor, horizon, cover, spacing, min_gain, exact, keep, hold,
                         prune)  # fmt: skip


#: The route prefix of each predictor, in the page's order.
PREFIX = {"truth": "", "optimistic": "optimistic, ", "completion": "completion, "}
#: The route suffix of tours kept between decisions.
KEPT = ", kept"
#: What comes before a held tour's ``hold`` in its route's name.
HELD = ", hold="
#: The route suffix of pruned tours (after a held tour's ``hold``).
PRUNED = ", pruned"


def run(family: str, count: int, horizons, cover: float, spacing: float, min_gain: int,
        out=None, done=None, overrides=(), predictors=("truth",), completion=None,
        keep: bool = False, hold: float = 0.0, prune: bool = False):  # fmt: skip
    """The episodes: on each plan nearest frontier, then a receding tour per predictor and
    horizon: over the true plan (``truth``), over unknown cells taken as free
    (``optimistic``), or over the prediction of ``completion`` (a file of
    ``map_completion.py fit``). Each row is written to ``out`` as soon as it is made, and
    the ``(route, plan)`` rows of ``done`` are kept, not run again. With ``keep`` the tours
    are kept between decisions (routes named ``..., kept``); with ``hold`` > 0 the last
    stop is held (``..., hold=H``); with ``prune`` the tours are pruned (``..., pruned``)."""
    from mapexplore.floorplan.sources import open_source

    def prepare(explorer, plan_name, td, args) -> None:
        horizon, model = args
        explorer.__class__ = PredictedTour
        truth = open_source(plan_name).plan.in_frame(explorer.grid)
        explorer.setup(truth, horizon, cover, spacing, min_gain, completion=model, keep=keep,
                       hold=hold, prune=prune)  # fmt: skip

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
        suffix = KEPT if keep else f"{HELD}{hold:g}" if hold else ""
        suffix += PRUNED if prune else ""
        routes += [(f"{prefix}horizon={h:g}{suffix}", (h, model)) for h in horizons]
    return episodes(family, count, routes, prepare, overrides, out, done)


def order(route: str) -> tuple[bool, int, float, bool, float]:
    """Tours planned afresh first, then kept ones; over the true plan, then the optimistic
    ones, then the completion's; by horizon, unpruned first, then by hold."""
    pruned = route.endswith(PRUNED)
    route = route.removesuffix(PRUNED)
    kept = route.endswith(KEPT)
    route, _, held = route.removesuffix(KEPT).partition(HELD)
    prefix, horizon = route.rsplit("horizon=", 1)
    kind = 2 if prefix.startswith("completion") else list(PREFIX.values()).index(prefix)
    return kept, kind, float(horizon), pruned, float(held or 0.0)


def label(route: str) -> str:
    """The route's name with its horizon's unit: ``optimistic, horizon=1 m, kept``."""
    return re.sub(r"(horizon=[^,]+)", r"\1 m", route, count=1)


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
    parser.add_argument("--hold", type=float, default=0.0,
                        help="keep the last stop first while the tour grows by at most "
                        "this share of its length (the entrant's algo.hold)")  # fmt: skip
    parser.add_argument("--prune", action="store_true",
                        help="drop the stops the drive between the others makes redundant "
                        "(the entrant's algo.prune)")  # fmt: skip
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
    if args.hold < 0 or (args.hold and args.keep):
        parser.error("--hold must be ≥ 0, and a kept tour holds no stop")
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
            args.keep, args.hold, args.prune)  # fmt: skip
    episodes = pd.read_csv(out / "episodes.csv")
    text = page(episodes, args.family, args.cover, args.spacing, args.min_gain, args.set)
    figure(episodes, args.family, out / "ratios.png", args.set, tour_groups(episodes),
           "receding tours")  # fmt: skip
    text += "\n![each plan's ratio, and the ratio of sums with its interval](ratios.png)\n"
    (out / "README.md").write_text(text)


if __name__ == "__main__":
    main()
