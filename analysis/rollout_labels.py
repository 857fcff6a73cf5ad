"""Goal choices labelled by rollout: what each of the ``k`` nearest goals costs in path to C,
measured by driving the rest of the episode in a copy of the whole simulation.

    python analysis/rollout_labels.py --family rooms --plans 0:40 --per-plan 30 \
        --out analysis/results/explorer/rollout_labels [--set env.lidar.max_range=2]

The nearest-frontier explorer runs one episode on each plan of the family's ``train`` split
(the hand scores' protocol otherwise: ``analysis/hand_scores.py``). At ``per_plan``
decisions drawn at random from the episode's (seeded by the plan's index; a drawn decision
with one goal is not labelled), each of goals ``1 .. k-1`` is taken in a copy of the
simulation and the nearest goal after it to the end, as ``analysis/rollout_bound.py`` does;
goal 0's route is the episode's own. A label is the decision's candidate observation
(:func:`~mapexplore.envs.decision.candidate_features`), its mask, and each tried goal's path
to C (m) and success: the value of each choice under the nearest-goal policy, which
approximate policy iteration fits (``analysis/fit_rollout_labels.py``).

Writes ``OUT/FAMILY/labels/<plan>.pt`` (one file a plan, written when its episode ends, so a
stopped run loses one plan at most and ``--resume`` goes on) and ``protocol.json``
(``--set``'s changes, ``k`` and ``per_plan``; ``--resume`` refuses a folder made with
others). A fixed number of labels a plan keeps a plan's cost linear in its length (each
rollout drives the rest of the episode) and weighs every plan alike.
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from rollout_bound import Scripted, add_set_arg, config, drive, make, reseed

from mapexplore.envs.decision import CANDIDATE_FEATURES, candidate_features


class Labeller:
    """Labels the decisions of ``explorer`` numbered in ``chosen`` (module docstring); the
    explorer itself always takes the nearest goal."""

    def __init__(self, explorer: Scripted, k: int, chosen: set[int], steps: int,
                 draws: int = 0, seed: int = 0) -> None:  # fmt: skip
        self.explorer, self.k, self.chosen, self.steps = explorer, int(k), chosen, int(steps)
        self.draws, self.seed = int(draws), int(seed)
        self.labels: list[dict] = []
        explorer.hook, explorer.before = self.choose, self.before

    def before(self, env, td) -> None:
        from mapexplore.run.training import dump_snapshot

        self.env, self.td, self.made, self.snap = env, td, [], None
        self.explorer_blob = dump_snapshot(self.explorer)

    def price(self, j: int, noise: int | None = None) -> tuple[bool, float]:
        """Goal ``j``'s success and path to C in a copy, its noise drawn anew from
        ``noise`` when given."""
        from mapexplore.run.training import dump_snapshot, load_snapshot

        if self.snap is None:
            self.snap = dump_snapshot((self.env, self.td))
        env, td = load_snapshot(self.snap)
        if noise is not None:
            reseed(env, [self.seed, self.explorer.decisions, noise])
        copy = load_snapshot(self.explorer_blob)
        copy.script = [*self.made, j]
        return drive(env, copy, td, self.steps)

    def choose(self, cands) -> int:
        n = min(self.k, len(cands.goals))
        if n > 1 and self.explorer.decisions in self.chosen:
            x = self.explorer
            obs, mask = candidate_features(x, cands, *x._seen, x.k, x.sensor_range)
            paths, success = [float("nan")] * self.k, [False] * self.k
            for j in range(1, n):
                success[j], paths[j] = self.price(j)
            draws = [[(False, float("nan"))] * self.k for _ in range(self.draws)]
            for r, row in enumerate(draws):
                row[:n] = [self.price(j, r) for j in range(n)]
            self.labels.append({"obs": obs, "mask": mask, "paths": paths, "success": success,
                                "draws": draws, "decision": x.decisions})  # fmt: skip
        self.made.append(0)
        return 0


def label_plan(cfg, params, plan: str, k: int, per_plan: int, seed: int, draws: int = 0) -> dict:
    """One episode of the nearest goal on ``plan`` with labels at ``per_plan`` of its
    decisions drawn with ``seed``, as tensors: ``obs``
    ``(n, K * F)``, ``mask`` ``(n, K)``, ``path_m`` and ``success`` ``(n, k)``, ``decision``
    ``(n,)``, and the episode's own ``episode_path_m``, ``episode_success``, ``decisions``."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        env, explorer, steps = make(cfg, params, plan)  # first the episode's decisions
        explorer.reset()
        drive(env, explorer, env.reset(), steps)
        count = explorer.decisions
        chosen = set(random.Random(seed).sample(range(1, count + 1), min(per_plan, count)))
        env, explorer, steps = make(cfg, params, plan)
        labeller = Labeller(explorer, k, chosen, steps, draws, seed)
        explorer.reset()
        success, path = drive(env, explorer, env.reset(), steps)
    rows = labeller.labels
    paths = torch.tensor([r["paths"] for r in rows], dtype=torch.float64).reshape(-1, k)
    ok = torch.tensor([r["success"] for r in rows], dtype=torch.bool).reshape(-1, k)
    paths[:, 0], ok[:, 0] = path, success  # goal 0: the episode's own route
    drawn = [[[p for _, p in row] for row in r["draws"]] for r in rows]
    drawn_ok = [[[s for s, _ in row] for row in r["draws"]] for r in rows]
    slots = params.max_candidates
    empty = torch.zeros(0, slots * len(CANDIDATE_FEATURES)), torch.zeros(0, slots, dtype=bool)
    return {
        "obs": torch.stack([r["obs"] for r in rows]) if rows else empty[0],
        "mask": torch.stack([r["mask"] for r in rows]) if rows else empty[1],
        "path_m": paths,
        "success": ok,
        "draw_path_m": torch.tensor(drawn, dtype=torch.float64).reshape(len(rows), draws, k),
        "draw_success": torch.tensor(drawn_ok, dtype=torch.bool).reshape(len(rows), draws, k),
        "decision": torch.tensor([r["decision"] for r in rows], dtype=torch.int64),
        "episode_path_m": float(path),
        "episode_success": bool(success),
        "decisions": int(explorer.decisions),
        "plan": plan,
    }


def plan_file(folder: Path, plan: str) -> Path:
    return folder / (plan.replace("gen:", "").replace("/", "-") + ".pt")


def run(family: str, plans: range, k: int, per_plan: int, folder: Path, overrides=(),
        draws: int = 0) -> None:  # fmt: skip
    """Label each plan of ``plans`` not yet in ``folder``."""
    torch.set_num_threads(1)
    cfg, params = config(overrides)
    folder.mkdir(parents=True, exist_ok=True)
    for i in plans:
        plan = f"gen:{family}/train/{i}"
        target = plan_file(folder, plan)
        if target.is_file():
            continue
        start = time.time()
        labels = label_plan(cfg, params, plan, k, per_plan, int(cfg.seed) + i, draws)
        tmp = target.with_suffix(".tmp")
        torch.save(labels, tmp)
        tmp.replace(target)
        print(f"{plan}: {len(labels['obs'])} labels, {labels['decisions']} decisions, "
              f"{time.time() - start:.0f} s", flush=True)  # fmt: skip


def plan_range(text: str) -> range:
    """``A:B`` (plans A to B-1) or ``N`` (plans 0 to N-1)."""
    a, _, b = text.partition(":")
    return range(int(a), int(b)) if b else range(int(a))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--family", default="rooms")
    parser.add_argument("--plans", type=plan_range, default=range(40), help="A:B or N")
    parser.add_argument("--k", type=int, default=2, help="nearest goals tried at a decision")
    parser.add_argument("--per-plan", type=int, default=30, help="decisions labelled a plan")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument(
        "--draws",
        type=int,
        default=0,
        help="also price every tried goal under this many fresh noise draws",
    )
    parser.add_argument("--resume", action="store_true", help="keep the plans labelled")
    add_set_arg(parser)
    args = parser.parse_args(argv)
    if args.k < 2 or args.per_plan < 1:
        parser.error("--k must be at least 2 and --per-plan at least 1")
    out = args.out / args.family
    protocol = {"set": args.set, "k": args.k, "per_plan": args.per_plan}
    if args.draws:
        protocol["draws"] = args.draws
    held = out / "protocol.json"
    if held.is_file():
        if not args.resume:
            parser.error(f"{out} holds labels; --resume adds to them")
        if json.loads(held.read_text()) != protocol:
            parser.error(f"{out} was made with {held.read_text().strip()}, not {protocol}")
    out.mkdir(parents=True, exist_ok=True)
    held.write_text(json.dumps(protocol) + "\n")
    run(args.family, args.plans, args.k, args.per_plan, out / "labels", args.set, args.draws)


if __name__ == "__main__":
    main()
