"""Fit the goal explorer's scorer to rollout labels (one step of approximate policy
iteration) and test the choice it learns on unseen plans, against the nearest goal.

    python analysis/fit_rollout_labels.py --labels analysis/results/explorer/rollout_labels/rooms \
        --out analysis/results/explorer/rollout_fit [--seeds 0,1,2] [--count 20]

The labels (``analysis/rollout_labels.py``) give, at decisions of the nearest-goal policy,
the path to C after each of the ``k`` nearest goals. The scorer
(:class:`~mapexplore.agents.goal_dqn.CandidateScorer`, or ``--scorer attention``) is fitted
so that its value of goal 0 minus its value of goal ``j`` is goal ``j``'s path minus goal
0's (Huber loss, labels where every tried goal reached C): it learns which of the ``k``
goals the rollout would take, and by how much, from the candidate features alone. Every
fifth labelled plan is held out (``check``); the fit keeps the epoch whose choice saves the
most path on them, and the margin of :data:`MARGINS` by which another goal must beat the
nearest one to be chosen. On ``check``, ``saved_m`` is the mean path (m) a decision's choice saves
over the nearest goal's, where the rollout's own choice saves ``best_m``; ``agree`` is the
share of decisions whose goals differ by more than 5 cm on which it picks the shorter
(``nearest_agrees``: the share the nearest goal would pick).

Each fitted scorer then chooses among the ``k`` nearest goals as
:class:`~mapexplore.envs.decision.GoalExplorer` in the hand scores' protocol
(``analysis/hand_scores.py``: one episode on each of the first ``count`` plans of the
family's ``val`` split, the labels' ``--set`` changes applied), and the nearest goal runs
on the same plans. Writes ``fits.csv`` (one row a seed: the check metrics), ``episodes.csv``
(one row a policy and plan), ``scorer-<seed>.pt`` (the weights) and ``README.md``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import pandas as pd
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from hand_scores import HandScore, paired_ratio

from mapexplore.envs.decision import CANDIDATE_FEATURES


def load(folder: Path) -> dict:
    """Every plan's labels in ``folder`` (``labels/*.pt``), concatenated, with ``plan``: the
    index of each label's plan file in name order."""
    files = sorted((folder / "labels").glob("*.pt"), key=lambda p: int(p.stem.rsplit("-", 1)[1]))
    if not files:
        raise FileNotFoundError(f"no labels in {folder / 'labels'}")
    parts = [torch.load(f) for f in files]
    keys = ["obs", "mask", "path_m", "success"]
    if all("draw_path_m" in p and p["draw_path_m"].shape[1] > 0 for p in parts):
        keys += ["draw_path_m", "draw_success"]
    out = {key: torch.cat([p[key] for p in parts]) for key in keys}
    out["plan"] = torch.cat([torch.full((len(p["obs"]),), i) for i, p in enumerate(parts)])
    out["plans"] = len(parts)
    return out


#: The margins (m) by which another goal must beat the nearest one to be chosen; the fit
#: keeps the one that saves most on ``check``.
MARGINS = (0.0, 0.05, 0.1, 0.2, 0.4, 0.8)


class FirstSlots(torch.nn.Module):
    """``scorer``'s values with every slot past the first ``k`` ruled out, and the nearest
    goal's raised by ``margin`` (m)."""

    def __init__(self, scorer: torch.nn.Module, k: int, margin: float = 0.0) -> None:
        super().__init__()
        self.scorer, self.k, self.margin = scorer, int(k), float(margin)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        q = self.scorer(obs)
        rest = torch.full_like(q[..., self.k :], -1e9)
        return torch.cat([q[..., :1] + self.margin, q[..., 1 : self.k], rest], -1)


def picks(scorer: torch.nn.Module, obs, mask, k: int, margin: float = 0.0) -> torch.Tensor:
    """The slot among the first ``k`` goals that ``scorer`` values most, the nearest goal's
    value raised by ``margin``."""
    with torch.no_grad():
        q = FirstSlots(scorer, k, margin)(obs)[:, :k]
    return torch.where(mask[:, :k], q, -torch.inf).argmax(-1)


def metrics(scorer, data: dict, rows: torch.Tensor, margin: float = 0.0) -> dict:
    """``saved_m``, ``best_m`` and ``agree`` (module docstring) over ``rows``."""
    path, k = data["path_m"][rows], data["path_m"].shape[1]
    pick = picks(scorer, data["obs"][rows], data["mask"][rows], k, margin)
    chosen = path.gather(1, pick[:, None]).squeeze(1)
    clear = path.max(1).values - path.min(1).values > 0.05
    shorter = path.argmin(1)
    return {
        "labels": int(len(rows)),
        "saved_m": float((path[:, 0] - chosen).mean()),
        "best_m": float((path[:, 0] - path.min(1).values).mean()),
        "agree": float((pick[clear] == shorter[clear]).float().mean()) if clear.any() else 0.0,
        "nearest_agrees": float((shorter[clear] == 0).float().mean()) if clear.any() else 0.0,
        "picks_other": float((pick != 0).float().mean()),
        "margin": float(margin),
    }


def noise(data: dict) -> dict | None:
    """How much of the labels' differences the noise makes, from labels priced again under
    fresh noise draws (``rollout_labels.py --draws``); ``None`` without them. Over the labels
    where every copy reached C: ``best_m`` is what the rollout's pick saves a decision over
    the nearest goal's, when it picks and is judged in the same noise; ``fair_m``, when it
    picks by the first fresh draw and is judged in the labels' own noise; ``agree``, the
    share of clear labels (goals 5 cm apart or more) whose shorter goal the first draw
    names (``nearest_agrees``: the share whose shorter goal is the nearest); ``spread_m``,
    the mean gap between a goal's path in two draws."""
    if "draw_path_m" not in data:
        return None
    ok = data["success"].all(1) & data["draw_success"].flatten(1).all(1)
    path, drawn = data["path_m"][ok], data["draw_path_m"][ok]
    pick = drawn[:, 0].argmin(1)
    clear = path.max(1).values - path.min(1).values > 0.05
    spread = (drawn[:, 0] - drawn[:, 1]).abs().mean() if drawn.shape[1] > 1 else float("nan")
    return {
        "labels": int(ok.sum()),
        "best_m": float((path[:, 0] - path.min(1).values).mean()),
        "fair_m": float((path[:, 0] - path.gather(1, pick[:, None]).squeeze(1)).mean()),
        "agree": float((pick[clear] == path[clear].argmin(1)).float().mean()),
        "nearest_agrees": float((path[clear].argmin(1) == 0).float().mean()),
        "spread_m": float(spread),
    }


def fit(data: dict, params, seed: int, epochs: int = 400, lr: float = 1e-3):
    """The scorer of ``params`` fitted to ``data``'s labels (module docstring), and its
    check metrics; the epoch whose choice saves the most path on ``check`` is kept."""
    from mapexplore.agents.goal_dqn import make_scorer

    torch.manual_seed(seed)
    ok = data["success"].all(1)
    check = data["plan"] % 5 == 4
    train_rows, check_rows = torch.where(ok & ~check)[0], torch.where(ok & check)[0]
    if len(train_rows) == 0 or len(check_rows) == 0:
        raise ValueError("the labels need five plans or more, each with a label")
    scorer = make_scorer(params, len(CANDIDATE_FEATURES))
    optim = torch.optim.Adam(scorer.parameters(), lr=lr)
    obs, path = data["obs"][train_rows], data["path_m"][train_rows].float()
    target = path[:, 1:] - path[:, :1]  # goal j's path minus goal 0's
    best, best_state = None, None
    for _ in range(epochs):
        q = scorer(obs)
        gap = q[:, :1] - q[:, 1 : path.shape[1]]
        loss = torch.nn.functional.huber_loss(gap, target)
        optim.zero_grad()
        loss.backward()
        optim.step()
        m = max((metrics(scorer, data, check_rows, x) for x in MARGINS),
                key=lambda m: m["saved_m"])  # fmt: skip
        if best is None or m["saved_m"] > best["saved_m"]:
            best = {**m, "loss": float(loss.detach())}
            best_state = {k: v.clone() for k, v in scorer.state_dict().items()}
    scorer.load_state_dict(best_state)
    best["train_labels"] = int(len(train_rows))
    return scorer, best


def test(policies: dict, family: str, count: int, overrides) -> pd.DataFrame:
    """One episode of each policy (name: scorer) on each of the first ``count`` val plans."""
    from omegaconf import OmegaConf
    from rollout_bound import config

    from mapexplore.agents.goal_dqn import GoalDQNAgent
    from mapexplore.envs.episode import episode_values
    from mapexplore.evaluation import evaluate_on

    cfg, params = config(overrides)

    class Source:
        def __init__(self, scorer):
            self.agent = type("FittedAgent", (), {"scorer": scorer})()

        def make(self, c, seed):
            return GoalDQNAgent.test_env(c, params, self.agent, seed)

    rows = []
    for name, scorer in policies.items():
        for i in range(count):
            plan = f"gen:{family}/val/{i}"
            c = OmegaConf.merge(cfg, {"env": {"floorplan": plan}})
            ep = evaluate_on(c, Source(scorer)).episodes[0]
            totals = episode_values(ep.last["next", "episode"])
            rows.append({"policy": name, "floorplan": plan, "success": int(totals["success"]),
                         "path_m": round(totals["trajectory_length_m"], 4)})  # fmt: skip
            print(name, plan, rows[-1]["success"], rows[-1]["path_m"], flush=True)
    return pd.DataFrame(rows)


def page(fits: pd.DataFrame, episodes: pd.DataFrame, protocol: dict, family: str, data) -> str:
    ref = episodes[episodes["policy"] == "nearest"].set_index("floorplan")
    changed = " ".join(protocol["set"]) or "none"
    lines = [
        f"# Rollout labels fitted, tested on `{family}` val plans",
        "",
        "Made by `analysis/fit_rollout_labels.py` (see its docstring); labels from "
        f"{data['plans']} train plans, k = {protocol['k']}, {protocol['per_plan']} a plan; "
        f"changes to the benchmark: `{changed}`. One episode a plan, so intervals are over "
        "plans; one fit a seed.",
        "",
        "| fit seed | train labels | check labels | margin (m) | agree (nearest's) | "
        "other goal taken | saved / decision (m) | rollout's (m) | "
        "path / nearest goal's (95 % CI) | at C |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for _, f in fits.iterrows():
        t = episodes[episodes["policy"] == f"fit-{int(f['seed'])}"].set_index("floorplan")
        r, lo, hi = paired_ratio(t, ref)
        lines.append(
            f"| {int(f['seed'])} | {int(f['train_labels'])} | {int(f['labels'])} | "
            f"{f['margin']:g} | {f['agree']:.3f} ({f['nearest_agrees']:.3f}) | "
            f"{f['picks_other']:.3f} | "
            f"{f['saved_m']:.4f} | {f['best_m']:.4f} | "
            f"{r:.3f} ({lo:.3f}–{hi:.3f}) | {int(t['success'].sum())}/{len(t)} |"
        )
    lines.append(f"\nThe nearest goal reached C on {int(ref['success'].sum())}/{len(ref)} plans.")
    return "\n".join(lines) + "\n"


def noise_page(m: dict, protocol: dict, family: str, plans: int) -> str:
    return "\n".join([
        f"# Rollout labels under fresh noise, `{family}` train plans",
        "",
        "Made by `analysis/fit_rollout_labels.py --noise-only` (see its `noise`); "
        f"{m['labels']} labels from {plans} plans, k = {protocol['k']}, "
        f"{protocol['per_plan']} a plan, {protocol['draws']} fresh draws; changes to the "
        f"benchmark: `{' '.join(protocol['set']) or 'none'}`.",
        "",
        "| saved / decision, picked and judged in one noise (m) | picked in a fresh draw (m) "
        "| fresh draw names the shorter goal (the nearest is) | gap between two draws (m) |",
        "| --- | --- | --- | --- |",
        f"| {m['best_m']:.4f} | {m['fair_m']:.4f} | {m['agree']:.3f} "
        f"({m['nearest_agrees']:.3f}) | {m['spread_m']:.4f} |",
    ]) + "\n"  # fmt: skip


def main(argv: list[str] | None = None) -> None:
    from rollout_bound import config

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--labels", type=Path, required=True, help="a rollout_labels folder")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--seeds", default="0,1,2", help="fit seeds (comma-separated)")
    parser.add_argument("--count", type=int, default=20, help="val plans tested")
    parser.add_argument("--epochs", type=int, default=400)
    parser.add_argument("--scorer", default="deepsets", help="deepsets or attention")
    parser.add_argument("--noise-only", action="store_true",
                        help="only the labels' noise (labels made with --draws)")  # fmt: skip
    args = parser.parse_args(argv)
    if not (args.labels / "protocol.json").is_file():
        parser.error(f"{args.labels} holds no protocol.json: not a rollout_labels folder")
    protocol = json.loads((args.labels / "protocol.json").read_text())
    family = args.labels.name
    torch.set_num_threads(1)
    try:
        data = load(args.labels)
        _, params = config([*protocol["set"], f"algo.scorer={args.scorer}"])
    except (FileNotFoundError, ValueError) as e:
        parser.error(str(e))
    args.out.mkdir(parents=True, exist_ok=True)
    if args.noise_only:
        m = noise(data)
        if m is None:
            parser.error(f"the labels of {args.labels} hold no fresh draws (--draws)")
        (args.out / "noise.json").write_text(json.dumps(m, indent=1) + "\n")
        (args.out / "README.md").write_text(noise_page(m, protocol, family, data["plans"]))
        return
    fits, policies = [], {"nearest": HandScore("nearest", 0.0, params.max_candidates)}
    for seed in [int(s) for s in args.seeds.split(",")]:
        scorer, m = fit(data, params, seed, args.epochs)
        torch.save(scorer.state_dict(), args.out / f"scorer-{seed}.pt")
        fits.append({"seed": seed, **m})
        print(fits[-1], flush=True)
        policies[f"fit-{seed}"] = FirstSlots(scorer.eval(), protocol["k"], m["margin"])
    fits = pd.DataFrame(fits)
    fits.to_csv(args.out / "fits.csv", index=False)
    episodes = test(policies, family, args.count, protocol["set"])
    episodes.to_csv(args.out / "episodes.csv", index=False)
    (args.out / "README.md").write_text(page(fits, episodes, protocol, family, data))


if __name__ == "__main__":
    main()
