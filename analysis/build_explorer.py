"""Training runs on generated plans (the goal-choosing explorer's, the reactive entrant's) as
a results page.

    python analysis/build_explorer.py runs/sweeps/explorer/explorer_short \
        --out analysis/results/explorer/explorer_short

Reads each finished run (one a seed) of an ``+experiment=explorer`` (or ``reactive``) sweep: its
``summary.json`` and ``episodes.csv``. The periodic and final tests ran on held-out ``val``
plans from their first starts; the nearest-frontier explorer is run here on the same plans,
with the same sensor and T, as the reference. Writes ``runs.csv``, ``val_tests.csv`` (every
test episode beside the reference's), ``curves.png`` (training success and the val path
ratio against frames: decisions or control steps) and ``README.md``; every number on the
page is read from those files.
"""

from __future__ import annotations

import argparse
import json
from functools import cache
from pathlib import Path

import numpy as np
import pandas as pd
import yaml


def _config(run: Path) -> dict:
    return yaml.safe_load((run / ".hydra" / "config.yaml").read_text())


#: Command-line overrides a page does not repeat: the experiment and budget it names, the
#: seed of each run, and settings that change no result.
_UNNAMED = ("seed=", "+experiment=", "budget=", "threads=", "hydra", "logger=")


def changes(run: Path) -> list[str]:
    """The run's command-line overrides that change its experiment's config (its seed and
    launcher settings left out)."""
    overrides = yaml.safe_load((run / ".hydra" / "overrides.yaml").read_text()) or []
    return [o for o in overrides if not o.startswith(_UNNAMED)]


@cache
def reference(plan_name: str, run: Path) -> dict:
    """The nearest-frontier explorer on ``plan_name`` from its first start, with ``run``'s
    sensor, SLAM and T: its episode row's success and path."""
    from omegaconf import OmegaConf

    from mapexplore.config import register_resolvers
    from mapexplore.envs.episode import episode_values
    from mapexplore.evaluation import evaluate
    from mapexplore.floorplan.generate import generated_key
    from mapexplore.policies import FrontierSource

    register_resolvers()
    cfg = OmegaConf.create(_config(run))
    cfg = OmegaConf.merge(cfg, {"env": {"floorplan": generated_key(plan_name), "start": "first"}})
    cfg.algo = OmegaConf.create({"name": "frontier", "gain_scale": 0.0})  # nearest frontier
    env, policy = FrontierSource().make(cfg, int(cfg.seed) + 10_000)
    env.set_seed(int(cfg.seed) + 10_000)
    ep = episode_values(evaluate(policy, env, 1, keep="none").episodes[0].last["next", "episode"])
    return {"ref_success": int(ep["success"]),
            "ref_path_m": round(ep["trajectory_length_m"], 4)}  # fmt: skip


def finished_runs(sweep: Path) -> list[Path]:
    """The sweep's jobs with a ``summary.json``, by seed (a job folder is named by its
    overrides: ``seed=0``, or ``budget.eval_every=1000,seed=0``)."""
    runs = [p.parent for p in sweep.glob("*/summary.json")]
    if not runs:
        raise SystemExit(f"{sweep}: no finished runs")
    return sorted(runs, key=lambda run: int(_config(run)["seed"]))


def best_frames(run: Path) -> int | None:
    """The frame count of the run's ``best.pt`` (``None`` without one)."""
    import torch

    path = run / "best.pt"
    return (
        int(torch.load(path, weights_only=False, map_location="cpu")["frames"])
        if path.is_file()
        else None
    )


def _both(tests: pd.DataFrame) -> pd.DataFrame:
    """The test episodes of plans that both the run and the reference mapped to C."""
    return tests[(tests.success == 1) & (tests.ref_success == 1)]


def _ratio(both: pd.DataFrame):
    """Path over the reference's path (summed over plans; per group of a groupby)."""
    return both.trajectory_length_m.sum() / both.ref_path_m.sum()


def val_ratios(tests: pd.DataFrame) -> dict[int, float]:
    """Each periodic test's path over the reference's, on the plans both mapped."""
    periodic = _both(tests[tests.eval_set == "periodic"]).groupby("env_steps")
    return _ratio(periodic).round(4).to_dict()


def load(sweep: Path) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    runs, tests, train = [], [], []
    for run in finished_runs(sweep):
        s = json.loads((run / "summary.json").read_text())
        rows = pd.read_csv(run / "episodes.csv")
        config = _config(run)
        seed = int(config["seed"])
        ev = rows[rows.phase == "eval"].copy()
        ref = pd.DataFrame([reference(p, run) for p in ev.floorplan], index=ev.index)
        ev = pd.concat([ev, ref], axis=1).assign(seed=seed)
        tests.append(ev)
        train.append(rows[rows.phase == "train"].assign(seed=seed))
        final = ev[ev.eval_set == "final"]
        both = _both(final)
        best = best_frames(run)
        runs.append({
            "seed": seed,
            "frames": s["frames"],
            "train_time_s": s["train_time_s"],
            "train_episodes": s["train_episodes"],
            "val_plans": len(final),
            "completeness": round(final.map_completeness.mean(), 3),
            "at_c": int(final.success.sum()),
            "ref_at_c": int(final.ref_success.sum()),
            "path_m": round(both.trajectory_length_m.mean(), 3),
            "ref_path_m": round(both.ref_path_m.mean(), 3),
            "path_ratio": round(_ratio(both), 4),
            "best_by": config["train"].get("best_by", "completeness"),
            "best_frames": best,
            "best_val_ratio": val_ratios(ev).get(best),
        })  # fmt: skip
    return pd.DataFrame(runs), pd.concat(tests), pd.concat(train)


def curves(runs: pd.DataFrame, tests: pd.DataFrame, train: pd.DataFrame, out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    for seed, g in train.groupby("seed"):
        a.plot(g.env_steps, g.success.rolling(20, min_periods=1).mean(), label=f"seed {seed}")
    a.set(xlabel="frames", ylabel="training episodes at C (last 20)", ylim=(0, 1.05))
    bests = dict(zip(runs.seed, runs.best_frames, strict=True))
    for seed, g in tests.groupby("seed"):
        best, ratio = bests[seed], pd.Series(val_ratios(g)).sort_index()
        (line,) = b.plot(ratio.index, ratio.values, marker="o", label=f"seed {seed}")
        if best in ratio.index:  # best.pt's test
            b.plot([best], [ratio[best]], marker="*", ms=16, color=line.get_color(), ls="none")
    b.axhline(1.0, color="grey", ls=":", lw=1)
    b.set(xlabel="frames", ylabel="val path / nearest frontier's (both at C)")
    for ax in (a, b):
        ax.legend()
    fig.tight_layout()
    path = out / "curves.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _md(df: pd.DataFrame) -> str:
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + " --- |" * len(cols)]
    lines += ["| " + " | ".join(str(v) for v in r) + " |" for r in df.itertuples(False)]
    return "\n".join(lines)


def page(runs: pd.DataFrame, study: str, algo: str, budget: str, lidar: dict,
         changed=()) -> str:  # fmt: skip
    ratio = runs.path_ratio
    spread = f"{ratio.mean():.3f} (range {ratio.min():.3f}–{ratio.max():.3f})"
    if ratio.isna().all():
        spread = "none (no final-test plan that both mapped)"
    return "\n".join([
        f"# `algo={algo}` on generated plans, budget `{budget}`",
        "",
        f"Runs of `+experiment={study} budget={budget}{''.join(' ' + c for c in changed)}` "
        f"({len(runs)} "
        f"seed{'s' if len(runs) != 1 else ''}; how they were "
        "made: [COMMANDS.md](COMMANDS.md)). Each trained on `gen:rooms/train` and was tested "
        "during and after training on `gen:rooms/val` plans from their first starts, with a "
        f"{lidar.get('max_range'):g} m lidar (range noise σ = {lidar.get('noise_std'):g} m). "
        "The nearest-frontier explorer ran on the same plans with the same sensor and T. "
        f"Mean path ratio to it on the final test's plans that both mapped: {spread}. "
        "`best_frames` is the periodic test kept as `best.pt` (by `best_by`; a star in the "
        "curves), `best_val_ratio` that test's path ratio.",
        "",
        _md(runs),
        "",
        "![training success and val path ratio](curves.png)",
        "",
        "Source files: [runs.csv](runs.csv), [val_tests.csv](val_tests.csv).",
        "",
    ])  # fmt: skip


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("sweep", type=Path)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    runs, tests, train = load(args.sweep)
    runs.to_csv(args.out / "runs.csv", index=False)
    keep = ["seed", "env_steps", "eval_set", "floorplan", "success", "map_completeness",
            "trajectory_length_m", "actions", "ref_success", "ref_path_m"]  # fmt: skip
    tests[keep].to_csv(args.out / "val_tests.csv", index=False)
    curves(runs, tests, train, args.out)
    first = finished_runs(args.sweep)[0]
    config = _config(first)
    names = config["study"], config["algo"]["name"], config["budget"]["name"]
    text = page(runs, *names, config["env"]["lidar"], changes(first))
    (args.out / "README.md").write_text(text)
    print((args.out / "README.md").read_text())


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
