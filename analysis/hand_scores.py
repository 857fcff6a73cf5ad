"""Hand-made goal scores over the goal explorer's candidates, against the nearest goal: how
much a fixed weighting of the candidate features shortens the path to C.

    python analysis/hand_scores.py --family rooms --out analysis/results/explorer/hand_scores

Each score is ``-path_m + weight * bonus`` over the candidate features of
:data:`~mapexplore.envs.decision.CANDIDATE_FEATURES` (``gain``: the unknown share within the
lidar's range of the goal; ``size``: the goal's frontier size, capped at 5 m; ``gain_size``:
their product). With weight 0 it is the nearest goal (the nearest-frontier explorer). The
``tour`` score looks one tour ahead, after the TSP distance cost of Kulich, Faigl and Přeučil
(ICRA 2011): ``-path_m - weight * tour_m``, where ``tour_m`` is the straight-line length of the
greedy nearest-neighbour tour from the goal through the other goals. Every
score runs as :class:`~mapexplore.envs.decision.GoalExplorer` with the unseen-plans
benchmark's protocol (``+experiment=unseen_plans``: 3.5 m lidar with noise, T = 25 steps per
m², first start, one episode) on the first ``count`` plans of the family's ``val`` split,
the rescuer on as in the learned explorer's tests. Writes ``episodes.csv`` (one row per score
and plan) and ``README.md`` (each score's success and its path over the nearest goal's on the
plans both mapped, with a paired bootstrap 95 % interval); every number on the page is read
from ``episodes.csv``.
"""

from __future__ import annotations

import argparse
import sys
import types
from pathlib import Path

import numpy as np
import pandas as pd
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))

from mapexplore.envs.decision import CANDIDATE_FEATURES

#: The bonuses a score may add to minus the path, by name.
BONUSES = ("gain", "size", "gain_size")
DEFAULT_SCORES = [("nearest", 0.0)] + [(b, w) for b in (*BONUSES, "tour") for w in (0.5, 1.0, 2.0)]


def tour_lengths(xy: np.ndarray) -> np.ndarray:
    """For each point, the length of the greedy nearest-neighbour tour that starts there and
    visits every other point (straight lines)."""
    d = np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1])
    out = np.zeros(len(xy))
    for start in range(len(xy)):
        left = np.ones(len(xy), dtype=bool)
        cur = start
        for _ in range(len(xy) - 1):
            left[cur] = False
            nxt = int(np.argmin(np.where(left, d[cur], np.inf)))
            out[start] += d[cur, nxt]
            cur = nxt
    return out


def tour_choice(weight: float):
    """A :meth:`GoalExplorer.choose` that takes the goal of least ``path + weight * tour``
    (the rescuer as in :class:`GoalExplorer`)."""

    def choose(explorer, cands) -> int:
        explorer.decisions += 1
        if explorer.stalled():
            explorer.rescues += 1
            return 0
        n = min(len(cands.goals), explorer.k)
        goals = np.asarray(cands.goals[:n])
        xy = explorer._xy(goals[:, 0], goals[:, 1])
        return int(np.argmin(cands.lengths[:n] + weight * tour_lengths(xy)))

    return choose


class HandScore(torch.nn.Module):
    """``-path_m + weight * bonus`` for each candidate slot of an observation."""

    def __init__(self, bonus: str, weight: float, slots: int) -> None:
        super().__init__()
        self.bonus, self.weight, self.slots = bonus, float(weight), slots

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x = obs.unflatten(-1, (self.slots, len(CANDIDATE_FEATURES)))
        f = {name: x[..., j] for j, name in enumerate(CANDIDATE_FEATURES)}
        bonus = {
            "nearest": torch.zeros_like(f["path_m"]),
            "gain": f["unknown_near"],
            "size": f["frontier_m"].clamp(max=1.0),
            "gain_size": f["unknown_near"] * f["frontier_m"].clamp(max=1.0),
        }[self.bonus]
        return -f["path_m"] + self.weight * bonus


def run(family: str, count: int, scores, overrides=()) -> pd.DataFrame:
    """One row per score and plan; ``overrides`` (Hydra's ``KEY=VALUE``) change the
    benchmark's config for every score."""
    from omegaconf import OmegaConf
    from rollout_bound import config

    from mapexplore.agents.goal_dqn import GoalDQNAgent
    from mapexplore.envs.episode import episode_values
    from mapexplore.evaluation import evaluate_on

    torch.set_num_threads(1)
    cfg, params = config(overrides)

    class Source:  # a policy source whose agent's scorer is the hand score
        def __init__(self, bonus, weight):
            kind = "nearest" if bonus == "tour" else bonus
            scorer = HandScore(kind, weight, params.max_candidates)
            self.agent = type("HandAgent", (), {"scorer": scorer})()
            self.choose = tour_choice(weight) if bonus == "tour" else None

        def make(self, c, seed):
            env, explorer = GoalDQNAgent.test_env(c, params, self.agent, seed)
            if self.choose is not None:
                explorer.choose = types.MethodType(self.choose, explorer)
            return env, explorer

    rows = []
    for bonus, weight in scores:
        for i in range(count):
            plan = f"gen:{family}/val/{i}"
            c = OmegaConf.merge(cfg, {"env": {"floorplan": plan}})
            ep = evaluate_on(c, Source(bonus, weight)).episodes[0]
            totals = episode_values(ep.last["next", "episode"])
            rows.append({"score": bonus, "weight": weight, "floorplan": plan,
                         "success": int(totals["success"]),
                         "path_m": round(totals["trajectory_length_m"], 4)})  # fmt: skip
            print(bonus, weight, plan, rows[-1]["success"], rows[-1]["path_m"], flush=True)
    return pd.DataFrame(rows)


def ratio_interval(path: np.ndarray, ref: np.ndarray, draws: int = 2000, seed: int = 0):
    """The ratio of mean paths and its paired bootstrap 95 % interval."""
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(path), size=(draws, len(path)))
    boot = path[idx].sum(axis=1) / ref[idx].sum(axis=1)
    return path.sum() / ref.sum(), np.quantile(boot, 0.025), np.quantile(boot, 0.975)


def paired_ratio(rows: pd.DataFrame, ref: pd.DataFrame):
    """:func:`ratio_interval` of ``rows``' paths over ``ref``'s (both indexed by plan) on the
    plans both reached C on."""
    both = rows.index[(rows["success"] == 1) & (ref.loc[rows.index, "success"] == 1)]
    return ratio_interval(rows.loc[both, "path_m"].to_numpy(), ref.loc[both, "path_m"].to_numpy())


def page(episodes: pd.DataFrame, family: str, overrides=()) -> str:
    ref = episodes[episodes["score"] == "nearest"].set_index("floorplan")
    changed = (
        ["", f"The benchmark's config changed by `{' '.join(overrides)}`, for every score."]
        if overrides
        else []
    )
    lines = [
        f"# Hand-made goal scores on `{family}` val plans",
        "",
        "Made by `analysis/hand_scores.py` (see its docstring for the protocol); one episode",
        f"per plan, {len(ref)} plans, so each interval is over plans, not seeds.",
        *changed,
        "",
        "| score | weight | at C | path / nearest goal's (95 % CI) |",
        "| --- | --- | --- | --- |",
    ]
    for (score, weight), t in episodes.groupby(["score", "weight"], sort=False):
        t = t.set_index("floorplan")
        r, lo, hi = paired_ratio(t, ref)
        lines.append(
            f"| {score} | {weight:g} | {int(t['success'].sum())}/{len(t)} | "
            f"{r:.3f} ({lo:.3f}–{hi:.3f}) |"
        )
    return "\n".join(lines) + "\n"


def parse_scores(text: str) -> list[tuple[str, float]]:
    """``NAME:WEIGHT,...`` as ``[(name, weight), ...]``; ``nearest`` leads, added if missing.
    A ``ValueError`` names a bad entry."""
    scores = []
    for item in filter(None, text.split(",")):
        name, _, weight = item.partition(":")
        if name not in ("nearest", *BONUSES, "tour"):
            known = ", ".join(("nearest", *BONUSES, "tour"))
            raise ValueError(f"unknown score {name!r}; the scores are {known}")
        try:
            scores.append((name, float(weight or 0.0)))
        except ValueError:
            raise ValueError(f"{item!r}: the weight is not a number") from None
    return [("nearest", 0.0)] + [s for s in scores if s[0] != "nearest"]


def main(argv: list[str] | None = None) -> None:
    from rollout_bound import add_set_arg, hold_protocol

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--family", default="rooms")
    parser.add_argument("--count", type=int, default=20)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument(
        "--page-only", action="store_true", help="rebuild README.md from episodes.csv"
    )
    parser.add_argument(
        "--only", help="run only the scores named (comma-separated, e.g. tour) and replace "
        "their rows of episodes.csv"
    )  # fmt: skip
    parser.add_argument(
        "--scores", help="the scores and weights to run, e.g. nearest:0,tour:0.5,size:-0.5 "
        "(the nearest goal always runs); the default is the nine bonuses and three tours"
    )  # fmt: skip
    add_set_arg(parser)
    args = parser.parse_args(argv)
    try:
        scores = parse_scores(args.scores) if args.scores else DEFAULT_SCORES
    except ValueError as e:
        parser.error(f"--scores: {e}")
    out = args.out / args.family
    if args.only:
        names = args.only.split(",")
        unknown = sorted(set(names) - {name for name, _ in scores})
        if unknown:
            known = ", ".join(dict.fromkeys(name for name, _ in scores))
            parser.error(f"--only: unknown scores {unknown}; the scores are {known}")
        if not (out / "episodes.csv").is_file():
            parser.error(f"--only replaces rows of {out / 'episodes.csv'}, which does not exist")
        hold_protocol(parser, out, args.set, reads=True, writes=False)
        new = run(args.family, args.count, [s for s in scores if s[0] in names], args.set)
        old = pd.read_csv(out / "episodes.csv")
        pd.concat([old[~old["score"].isin(names)], new]).to_csv(out / "episodes.csv", index=False)
    elif args.page_only:
        hold_protocol(parser, out, args.set, reads=True, writes=False)
    else:
        out.mkdir(parents=True, exist_ok=True)
        hold_protocol(parser, out, args.set, reads=False, writes=True)
        run(args.family, args.count, scores, args.set).to_csv(out / "episodes.csv", index=False)
    episodes = pd.read_csv(out / "episodes.csv")
    (out / "README.md").write_text(page(episodes, args.family, args.set))


if __name__ == "__main__":
    main()
