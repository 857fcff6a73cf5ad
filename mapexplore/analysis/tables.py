"""The thesis's tables from loaded runs (:func:`mapexplore.analysis.load.load_runs`).

Conventions (each table's docstring says which rows it reads):

* **Test performance** uses the ``final`` evaluation rows: the thesis's 11 noise-free
  episodes from the training start (§5.1). Per group: map completeness mean and variance (as
  fractions), reward mean and variance, crash steps per episode, success rate, mean and best
  (shortest successful, else longest-mapping) trajectory length.
* **Transfer** tables use the ``transfer`` rows (``eval.plans``), tagged with the plan and
  start they were measured on.
* **Groups** are the method and the training plan, and also each of :data:`SETTINGS` (start
  mode, SLAM, curiosity ``k`` and ``alpha``, the weights of added reward terms) that the
  runs of one such group vary, so that runs of different settings are never pooled into
  one row.
* **Seeds**: with several runs per group, ``runs`` counts them and ``across_seeds`` adds
  the mean of the per-run means with a 95 % percentile-bootstrap confidence interval and the
  interquartile mean (IQM, the mean of the middle 50 %), as rliable recommends for RL.
* **Convergence step** (Fig. 5.1c / 5.4d): the training success, smoothed by a trailing
  moving average over ``window`` episodes, is 1.0 from some episode on until the end of
  training; the convergence step is the ``env_steps`` of the first such episode. ``NaN``
  when training never reaches it (the thesis's "did not converge"). The thesis stopped
  training once it converged; ``first_convergence_step`` is where that rule would have stopped
  ours, the first episode at which the smoothed success is 1.0, whatever follows.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

from mapexplore.analysis import thesis
from mapexplore.analysis.load import ADDED_TERMS

GROUP = ["method", "trained_on"]
#: Config columns that also split every table's groups, where the runs take more than one
#: value of them (a ``k_tuning`` grid, ``random_start``'s two start modes, a run with an
#: added idle cost beside runs without): without them the runs of different settings would
#: pool into one row of their method.
SETTINGS = ["train_start", "slam", "curiosity_k", "curiosity_alpha", *ADDED_TERMS]


def group_by(rows: pd.DataFrame, base: list[str] | None = None) -> list[str]:
    """``base`` (default :data:`GROUP`) and every :data:`SETTINGS` column that takes more
    than one value within one group of ``base`` in ``rows`` (missing values, as in the runs
    of another reward, aside): a setting that only follows the group, such as curiosity's k
    per training plan, adds nothing."""
    base = list(base or GROUP)
    if rows.empty:
        return base
    groups = rows.groupby(base, dropna=False)
    varied = [
        c
        for c in SETTINGS
        if c in rows.columns and c not in base and (groups[c].nunique() > 1).any()
    ]
    return [*base, *varied]


def iqm(values) -> float:
    """Interquartile mean: the mean of the middle 50 % (``scipy.stats.trim_mean(x, 0.25)``)."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    return float(stats.trim_mean(x, 0.25)) if len(x) else float("nan")


def bootstrap_ci(values, level: float = 0.95, resamples: int = 2000, seed: int = 0):
    """Percentile-bootstrap CI of the mean; ``(nan, nan)`` for fewer than two values."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if len(x) < 2:
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    means = rng.choice(x, size=(resamples, len(x)), replace=True).mean(axis=1)
    lo, hi = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


def _best_length(g: pd.DataFrame) -> float:
    ok = g[g["success"] == 1]
    if len(ok):
        return float(ok["trajectory_length_m"].min())
    return float(g.sort_values("map_completeness").iloc[-1]["trajectory_length_m"])


def episode_stats(rows: pd.DataFrame, by: list[str]) -> pd.DataFrame:
    """Per group of ``by``: the thesis's test-performance statistics over episodes."""
    if rows.empty:
        return pd.DataFrame(columns=[*by, "episodes"])
    out = []
    for key, g in rows.groupby(by, sort=True, dropna=False):
        key = key if isinstance(key, tuple) else (key,)
        out.append(
            {
                **dict(zip(by, key, strict=True)),
                "runs": g["run"].nunique(),
                "episodes": len(g),
                "completeness_mean": g["map_completeness"].mean(),
                "completeness_var": g["map_completeness"].var(ddof=0),
                "reward_mean": g["reward"].mean(),
                "reward_var": g["reward"].var(ddof=0),
                "crashes_mean": g["crash_steps"].mean(),
                "success_rate": g["success"].mean(),
                "trajectory_length_mean_m": g["trajectory_length_m"].mean(),
                "best_trajectory_m": _best_length(g),
            }
        )
    return pd.DataFrame(out)


def across_seeds(rows: pd.DataFrame, by: list[str], metric: str = "map_completeness"):
    """Per group: the per-run means of ``metric`` summarised across runs (seeds): mean,
    95 % bootstrap CI and IQM."""
    if rows.empty:
        return pd.DataFrame(columns=by)
    per_run = rows.groupby([*by, "run"], dropna=False)[metric].mean().reset_index()
    out = []
    for key, g in per_run.groupby(by, sort=True, dropna=False):
        key = key if isinstance(key, tuple) else (key,)
        lo, hi = bootstrap_ci(g[metric])
        out.append(
            {
                **dict(zip(by, key, strict=True)),
                "runs": len(g),
                f"{metric}_seed_mean": g[metric].mean(),
                f"{metric}_ci_low": lo,
                f"{metric}_ci_high": hi,
                f"{metric}_iqm": iqm(g[metric]),
            }
        )
    return pd.DataFrame(out)


def _with_seeds(rows: pd.DataFrame, by: list[str]) -> pd.DataFrame:
    table = episode_stats(rows, by)
    if table.empty:
        return table
    seeds = across_seeds(rows, by).drop(columns="runs")
    return table.merge(seeds, on=by, how="left")


def final_performance(episodes: pd.DataFrame) -> pd.DataFrame:
    """Fig. 5.2a / 5.5c: ``final`` evaluation per method and training plan, with the
    thesis's completeness, success and best trajectory beside ours where it reported them."""
    rows = episodes[(episodes["phase"] == "eval") & (episodes["eval_set"] == "final")]
    table = _with_seeds(rows, group_by(episodes))
    if table.empty:
        return table
    ref = table.apply(lambda r: thesis.reported_test(r["method"], r["trained_on"]), axis=1)
    for col in ("completeness", "success", "crashes", "best_trajectory_m"):
        table[f"thesis_{col}"] = [None if r is None else r.get(col) for r in ref]
    return table


def transfer(episodes: pd.DataFrame, by: list[str] | None = None) -> pd.DataFrame:
    """Transfer rows per group and evaluation plan (``floorplan``)."""
    by = group_by(episodes, by)
    rows = episodes[(episodes["phase"] == "eval") & (episodes["eval_set"] == "transfer")]
    return _with_seeds(rows, [*by, "floorplan"])


def generalization(episodes: pd.DataFrame, by: list[str] | None = None) -> pd.DataFrame:
    """Table 5.1: per group, completeness and success on the training plan (Env1) and on
    every other evaluated plan (Env2), with ``μ₂ − μ₁``; ``transfer`` rows only (the same
    starts and repeats on both plans). Thesis numbers beside ours where it reported them."""
    by = group_by(episodes, by)
    t = transfer(episodes, by)
    if t.empty:
        return pd.DataFrame(columns=[*by, "env2"])
    out = []
    for key, g in t.groupby(by, sort=True, dropna=False):
        key = key if isinstance(key, tuple) else (key,)
        info = dict(zip(by, key, strict=True))
        trained_on = g["trained_on"].iloc[0] if "trained_on" in g else info.get("trained_on")
        own = g[g["floorplan"] == trained_on]
        # the training plan's row, or all-NaN when it was not evaluated from these starts
        env1 = own.iloc[0] if len(own) else pd.Series(np.nan, index=g.columns)
        for _, env2 in g[g["floorplan"] != trained_on].iterrows():
            row = {**info, "env1": trained_on, "env2": env2["floorplan"]}
            for env, src in (("env1", env1), ("env2", env2)):
                row[f"completeness_{env}"] = src["completeness_mean"]
                row[f"success_{env}"] = src["success_rate"]
                # seed spread: 95 % bootstrap interval of the per-run means on the plan
                for side in ("low", "high"):
                    row[f"completeness_{env}_ci_{side}"] = src[f"map_completeness_ci_{side}"]
            row["mu2_minus_mu1"] = row["completeness_env2"] - row["completeness_env1"]
            row["runs"] = env2["runs"]
            ref = thesis.generalization(
                info.get("method"), trained_on, env2["floorplan"], info.get("train_start")
            )
            for k in ("completeness_env1", "completeness_env2", "success_env1", "success_env2"):
                row[f"thesis_{k}"] = None if ref is None else ref.get(k)
            out.append(row)
    return pd.DataFrame(out)


def random_starts(episodes: pd.DataFrame) -> pd.DataFrame:
    """Table 5.2: transfer performance by training start mode (``first`` vs ``uniform``)."""
    return generalization(episodes, by=["method", "trained_on", "train_start"])


def ddpg_vs_drqn(episodes: pd.DataFrame) -> pd.DataFrame:
    """Table 5.3: per algorithm and reward, completeness and success on every plan
    evaluated (the training plan's final rows and the transfer rows)."""
    rows = episodes[
        (episodes["phase"] == "eval") & episodes["eval_set"].isin(["final", "transfer"])
    ]
    rows = rows[rows["algo"].isin(["ddpg", "drqn", "dqn"])]
    by = ["method", "algo", "reward_structure", "trained_on", "eval_set", "floorplan"]
    table = _with_seeds(rows, group_by(episodes, by))
    if table.empty:
        return table
    ref = [thesis.drqn(m, p) for m, p in zip(table["method"], table["floorplan"], strict=True)]
    table["thesis_completeness"] = [None if r is None else r["completeness"] for r in ref]
    table["thesis_success"] = [None if r is None else r["success"] for r in ref]
    return table


#: A pose change below this (m, or rad of heading) is no motion: the kept poses are
#: rounded to 1e-4, so anything visible in them counts.
STILL_TOL = 0.5e-4


def motion(
    trajectories: pd.DataFrame, episodes: pd.DataFrame, per_run: bool = False
) -> pd.DataFrame:
    """Whether test episodes drive at all, from the kept poses (``Runs.trajectories``).

    Per episode: ``steps``, ``moving_steps`` (steps whose true pose changed by more than
    :data:`STILL_TOL` in x, y or heading) and ``last_move_step`` (the step after which the
    pose never changes again; 0 for a robot that never moves), ``path_m`` (distance driven)
    and ``turn_rad`` (heading turned through, in absolute value), which tell a robot that
    turns on the spot from one that stands still. Per method, training plan (and varied
    setting, :func:`group_by`), eval set and plan: their means, the largest
    ``last_move_step``, ``stopped_share``, the fraction of episodes whose robot stands still
    from the first tenth of the episode to its end, and ``stopped_runs``, the runs in which
    every such episode does. ``per_run`` gives one row per run (with its ``seed``) instead.
    Empty without kept poses.
    """
    cols = [*group_by(episodes), *(["seed", "run"] if per_run else []), "eval_set", "floorplan"]
    if trajectories.empty:
        return pd.DataFrame(columns=cols)
    per_episode = []
    for (run, episode), t in trajectories.groupby(["run", "episode"], sort=False):
        t = t.sort_values("t")
        pose = t[["x", "y", "yaw"]].to_numpy(dtype=float)
        step = np.diff(pose, axis=0)
        step[:, 2] = (step[:, 2] + np.pi) % (2 * np.pi) - np.pi  # +pi and -pi: one heading
        step = np.abs(step)
        path = float(np.hypot(step[:, 0], step[:, 1]).sum())
        moving = (step > STILL_TOL).any(axis=1)
        last = int(np.nonzero(moving)[0][-1]) + 1 if moving.any() else 0
        steps = len(moving)
        per_episode.append(
            {
                "run": run,
                "episode": int(episode),
                "steps": steps,
                "moving_steps": int(moving.sum()),
                "last_move_step": last,
                "path_m": path,
                "turn_rad": float(step[:, 2].sum()),
                "stopped": bool(steps > 0 and last <= steps / 10),
            }
        )
    keys = [c for c in cols if c != "run"]
    evals = episodes[episodes["phase"] == "eval"][["run", "episode", *keys]]
    rows = pd.DataFrame(per_episode).merge(evals, on=["run", "episode"])
    out = []
    for key, g in rows.groupby(cols, sort=True, dropna=False):
        out.append(
            {
                **dict(zip(cols, key, strict=True)),
                "runs": g["run"].nunique(),
                "episodes": len(g),
                "steps_mean": g["steps"].mean(),
                "moving_steps_mean": g["moving_steps"].mean(),
                "last_move_step_mean": g["last_move_step"].mean(),
                "last_move_step_max": int(g["last_move_step"].max()),
                "path_m_mean": g["path_m"].mean(),
                "turn_rad_mean": g["turn_rad"].mean(),
                "stopped_share": g["stopped"].mean(),
                "stopped_runs": int(g.groupby("run")["stopped"].all().sum()),
            }
        )
    return pd.DataFrame(out) if out else pd.DataFrame(columns=cols)


def curiosity_grid(episodes: pd.DataFrame) -> pd.DataFrame:
    """§4.2.4 / §6.2.2 (``k_tuning``): the final test per curiosity novelty distance ``k``
    and bonus ``alpha``, with the seed spread, for the runs trained with the curiosity
    reward; empty when there are none or every run used the same ``(k, alpha)``."""
    cols = ["method", "trained_on", "curiosity_k", "curiosity_alpha"]
    if not set(cols) <= set(episodes.columns):
        return pd.DataFrame(columns=cols)
    rows = episodes[
        (episodes["phase"] == "eval")
        & (episodes["eval_set"] == "final")
        & (episodes["reward_structure"] == "curiosity")
        & (episodes["algo"] != "frontier")
    ].dropna(subset=["curiosity_k", "curiosity_alpha"])
    if len(rows[["curiosity_k", "curiosity_alpha"]].drop_duplicates()) < 2:
        return pd.DataFrame(columns=cols)
    return _with_seeds(rows, group_by(rows, cols))


def convergence_step(train_rows: pd.DataFrame, window: int = 10) -> float:
    """The first ``env_steps`` from which the trailing ``window``-episode mean success is
    1.0 until the end of training; ``nan`` if it never is (see the module docstring)."""
    rows = train_rows.sort_values("episode")
    if len(rows) < window:
        return float("nan")
    smooth = rows["success"].astype(float).rolling(window).mean().to_numpy()
    ok = smooth >= 1.0 - 1e-9
    if not ok[-1]:
        return float("nan")
    last_bad = np.nonzero(~ok)[0]
    first = last_bad[-1] + 1 if len(last_bad) else window - 1
    return float(rows["env_steps"].to_numpy()[first])


def first_convergence_step(train_rows: pd.DataFrame, window: int = 10) -> float:
    """The first ``env_steps`` at which the trailing ``window``-episode mean success is 1.0
    (where the thesis's runs stopped training); ``nan`` if it never is."""
    rows = train_rows.sort_values("episode")
    smooth = rows["success"].astype(float).rolling(window).mean().to_numpy()
    hit = np.nonzero(smooth >= 1.0 - 1e-9)[0]
    return float(rows["env_steps"].to_numpy()[hit[0]]) if len(hit) else float("nan")


def convergence(episodes: pd.DataFrame, window: int = 10) -> pd.DataFrame:
    """Fig. 5.1c / 5.4d: convergence step per run, then per group across seeds, with the
    thesis's steps beside ours."""
    train = episodes[episodes["phase"] == "train"]
    by = group_by(episodes)
    if train.empty:
        return pd.DataFrame(columns=[*by, "convergence_step"])
    per_run = (
        train.groupby([*by, "run"], dropna=False)
        .apply(
            lambda g: pd.Series(
                {
                    "convergence_step": convergence_step(g, window),
                    "first_convergence_step": first_convergence_step(g, window),
                }
            ),
            include_groups=False,
        )
        .reset_index()
    )
    out = []
    for key, g in per_run.groupby(by, sort=True, dropna=False):
        steps, first = g["convergence_step"], g["first_convergence_step"]
        out.append(
            {
                **dict(zip(by, key, strict=True)),
                "runs": len(g),
                "converged_runs": int(steps.notna().sum()),
                "convergence_step_mean": steps.mean(),
                "convergence_step_min": steps.min(),
                "converged_once_runs": int(first.notna().sum()),
                "first_convergence_step_mean": first.mean(),
                "first_convergence_step_min": first.min(),
                "thesis_convergence_step": thesis.convergence(key[0], key[1]),
                "window": window,
            }
        )
    return pd.DataFrame(out)


def to_markdown(table: pd.DataFrame, digits: int = 3) -> str:
    """A Markdown table (pipe format) with floats rounded to ``digits``."""
    if table.empty:
        return "(no rows)\n"
    cols = list(table.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for row in table.itertuples(index=False, name=None):  # keeps each column's own type
        cells = []
        for v in row:
            if isinstance(v, float):
                cells.append("" if np.isnan(v) else f"{v:.{digits}f}")
            else:
                cells.append("" if v is None else str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
