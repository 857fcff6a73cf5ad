"""The thesis's figures from loaded runs, with matplotlib (headless ``Agg``).

Every function returns a ``matplotlib.figure.Figure`` (or ``None`` when the runs hold no data
for it) so the notebook can show it and :func:`save` write it as PNG.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from mapexplore.analysis.load import Runs
from mapexplore.analysis.tables import GROUP, group_by


def save(fig, path: Path) -> Path | None:
    if fig is None:
        return None
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def _settings(row, by: list[str], shown: tuple[str, ...]) -> str:
    """``", k=v"`` for every group column of ``by`` but those ``shown`` already (the varied
    settings of :func:`mapexplore.analysis.tables.group_by`)."""
    return "".join(
        f", {c}={row[c]:g}" if isinstance(row[c], float) else f", {c}={row[c]}"
        for c in by
        if c not in shown
    )


def _smooth(y: np.ndarray, window: int) -> np.ndarray:
    return pd.Series(y).rolling(window, min_periods=1).mean().to_numpy()


def learning_curves(runs: Runs, window: int = 10, trained_on: str | None = None):
    """Fig. 5.1a/b, 5.4a/b: smoothed map completeness and actions per training episode over
    env steps, one line per method (and varied setting, see
    :func:`mapexplore.analysis.tables.group_by`; mean over seeds) with a min-max band across
    seeds."""
    train = runs.episodes[runs.episodes["phase"] == "train"]
    if trained_on is not None:
        train = train[train["trained_on"] == trained_on]
    if train.empty:
        return None
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    by = group_by(train)
    for key, g in train.groupby(by, sort=True, dropna=False):
        info = dict(zip(by, key, strict=True))
        label = f"{info['method']} ({info['trained_on']}{_settings(info, by, tuple(GROUP))})"
        grid = np.linspace(g["env_steps"].min(), g["env_steps"].max(), 100)
        for ax, col in zip(axes, ("map_completeness", "actions"), strict=True):
            curves = []
            for _, r in g.groupby("run"):
                r = r.sort_values("episode")
                if len(r) < 2:
                    continue
                s = _smooth(r[col].to_numpy(float), window)
                curves.append(np.interp(grid, r["env_steps"].to_numpy(float), s))
            if not curves:
                continue
            c = np.array(curves)
            (line,) = ax.plot(grid, c.mean(axis=0), label=label)
            if len(c) > 1:
                ax.fill_between(
                    grid, c.min(axis=0), c.max(axis=0), alpha=0.2, color=line.get_color()
                )
    axes[0].set_ylabel(f"map completeness (mean of {window} episodes)")
    axes[1].set_ylabel(f"actions per episode (mean of {window})")
    for ax in axes:
        ax.set_xlabel("env steps")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def _best_posed(runs: Runs, traj: pd.DataFrame, plan, eval_set: str, title: str):
    """The best episodes of the runs whose poses were kept, and ``title`` saying how many
    runs with such episodes were left out for want of poses (runs reloaded from a results
    folder that had not kept them)."""
    posed = set(traj["run"]) if len(traj) else set()
    left_out = len(set(_tests(runs, plan, eval_set)["run"]) - posed)
    best = best_episodes(runs, plan=plan, eval_set=eval_set, among=posed)
    return best, title + (f" ({left_out} runs without kept poses left out)" if left_out else "")


def completeness_over_episode(runs: Runs, plan: str | None = None):
    """Fig. 5.5a: map completeness over the steps of the best final test episode of each
    method (needs the ``map_completeness`` column of ``eval_trajectories.csv``)."""
    traj = runs.trajectories()
    if traj.empty or "map_completeness" not in traj.columns:
        return None
    where = plan or "each plan"
    best, title = _best_posed(runs, traj, plan, "final", f"best final test per method on {where}")
    if best.empty:
        return None
    fig, ax = plt.subplots(figsize=(6, 3.8))
    ax.set_title(title, fontsize=8)
    by = group_by(best, ["method", "floorplan"])
    for _, b in best.iterrows():
        t = traj[(traj["run"] == b["run"]) & (traj["episode"] == b["episode"])]
        label = f"{b['method']} ({b['floorplan']}{_settings(b, by, ('method', 'floorplan'))})"
        ax.plot(t["t"], t["map_completeness"], label=label)
    threshold = runs.episodes["threshold"].dropna()
    ax.axhline(float(threshold.iloc[0]) if len(threshold) else 0.93, ls="--", c="k", lw=0.8)
    ax.set_xlabel("step of the test episode")
    ax.set_ylabel("map completeness")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def curiosity_grid(table: pd.DataFrame):
    """Final test completeness against the curiosity reward's ``k``, one line per ``alpha``,
    with the seeds' 95 % bootstrap interval (the ``curiosity_grid`` table)."""
    if table.empty or "map_completeness_seed_mean" not in table.columns:
        return None
    fig, ax = plt.subplots(figsize=(6, 3.8))
    for (method, plan, alpha), g in table.groupby(["method", "trained_on", "curiosity_alpha"]):
        g = g.sort_values("curiosity_k")
        mean = g["map_completeness_seed_mean"].to_numpy()
        err = [mean - g["map_completeness_ci_low"], g["map_completeness_ci_high"] - mean]
        ax.errorbar(
            g["curiosity_k"],
            mean,
            yerr=err,
            marker="o",
            capsize=3,
            label=f"{method} on {plan}, alpha={alpha:g}",
        )
    ax.set_xlabel("novelty distance k (m)")
    ax.set_ylabel("final test map completeness")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def _tests(runs: Runs, plan: str | None, eval_set: str) -> pd.DataFrame:
    ev = runs.episodes[(runs.episodes["phase"] == "eval") & (runs.episodes["eval_set"] == eval_set)]
    return ev if plan is None else ev[ev["floorplan"] == plan]


def best_episodes(
    runs: Runs, plan: str | None = None, eval_set: str = "final", among=None
) -> pd.DataFrame:
    """The best evaluation episode per method and plan (and varied setting, see
    :func:`mapexplore.analysis.tables.group_by`): highest completeness, then shortest (of
    the runs ``among`` when given)."""
    ev = _tests(runs, plan, eval_set)
    if among is not None:
        ev = ev[ev["run"].isin(among)]
    if ev.empty:
        return ev
    ev = ev.sort_values(["map_completeness", "trajectory_length_m"], ascending=[False, True])
    by = group_by(ev, ["method", "floorplan"])
    return ev.groupby(by, sort=True, dropna=False).head(1)


def _draw_plan(ax, plan_name: str) -> None:
    from mapexplore.floorplan import load_floorplan

    plan = load_floorplan(plan_name)
    for x0, y0, x1, y1 in plan.walls:
        ax.plot([x0, x1], [y0, y1], c="k", lw=1.5)
    for s in plan.starts:
        ax.plot(s.x, s.y, "k^", ms=5)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def best_trajectories(runs: Runs, plan: str, eval_set: str = "final"):
    """Fig. 5.3 / 5.7: the best episode of every method (frontier included) drawn on
    ``plan`` with its length."""
    traj = runs.trajectories()
    if traj.empty:
        return None
    best, title = _best_posed(runs, traj, plan, eval_set, f"best {eval_set} episodes on {plan}")
    if best.empty:
        return None
    fig, ax = plt.subplots(figsize=(6, 5))
    _draw_plan(ax, plan)
    by = group_by(best, ["method", "floorplan"])
    for _, b in best.iterrows():
        t = traj[(traj["run"] == b["run"]) & (traj["episode"] == b["episode"])]
        setting = _settings(b, by, ("method", "floorplan"))
        length, share = b["trajectory_length_m"], b["map_completeness"]
        ax.plot(
            t["x"], t["y"], lw=1.2, label=f"{b['method']}{setting}: {length:.2f} m, {share:.0%}"
        )
    ax.set_title(title, fontsize=8)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    fig.tight_layout()
    return fig


def per_start_trajectories(runs: Runs, method: str, plan: str):
    """Fig. 5.9 / 5.12: one transfer episode per start of ``plan`` for ``method`` (the best
    of the repeats from each start)."""
    traj = runs.trajectories()
    ev = runs.episodes
    ev = ev[
        (ev["phase"] == "eval")
        & (ev["eval_set"] == "transfer")
        & (ev["method"] == method)
        & (ev["floorplan"] == plan)
    ]
    if traj.empty:
        return None
    ev = ev[ev["run"].isin(set(traj["run"]))]
    if ev.empty:
        return None
    ev = ev.sort_values(["map_completeness", "trajectory_length_m"], ascending=[False, True])
    fig, ax = plt.subplots(figsize=(6, 5))
    _draw_plan(ax, plan)
    for _, b in ev.groupby("start", sort=True).head(1).iterrows():
        t = traj[(traj["run"] == b["run"]) & (traj["episode"] == b["episode"])]
        ax.plot(t["x"], t["y"], lw=1.2, label=f"{b['start']}: {b['map_completeness']:.0%}")
    ax.set_title(f"{method} on {plan}, per start")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    fig.tight_layout()
    return fig


def final_map(runs: Runs, run: str):
    """The final SLAM map of a run's best evaluation episode (``best_eval_map.png``)."""
    from PIL import Image

    path = runs.record(run, "best_eval_map.png")
    if path is None:
        return None
    fig, ax = plt.subplots(figsize=(5, 4))
    ax.imshow(np.asarray(Image.open(path)), cmap="gray")
    ax.set_title(run, fontsize=7)
    ax.set_xticks([])
    ax.set_yticks([])
    fig.tight_layout()
    return fig
