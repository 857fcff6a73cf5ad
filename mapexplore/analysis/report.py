"""The reproduction report, built from the committed results: ``analysis/REPRODUCTION.md``
(the findings table, the protocol, the deviations, the studies) and one page per study
(``analysis/results/<study>/README.md``: its tables and figures, the budget in its heading).

Every number on these pages is read from a results file or a config file as the page is
built; the template (``analysis/REPRODUCTION.template.md``) types none. Placeholders:

* ``{{findings}}``, ``{{studies}}``, ``{{appendix}}``: the findings table and the study lists;
* ``{{conf:FILE:KEY}}``: a value of ``conf/FILE`` (``{{conf:budget/thesis.yaml:frames}}``);
* ``{{cfg:KEY}}``: a value of the app's config at ``budget=thesis`` (``{{cfg:episode.max_steps}}``);
* ``{{seeds:STUDY}}``, ``{{seeds:STUDY:PLAN}}``: how many seeds each arm of a study (trained
  on ``PLAN``) ran (the range, if they differ);
* ``{{const:min_seeds_for_ci}}``, ``{{const:ci_level}}``: the spread's rule.

Spread: below 5 seeds a study's spread is the range of its seeds' values, called that.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pandas as pd
import yaml

from mapexplore.analysis import thesis

#: Studies at the thesis's budget, in report order: folder, title, thesis section.
STUDIES = [
    ("reward_comparison_thesis", "Reward comparison", "§5.1, Fig. 5.1–5.5"),
    ("reward_comparison_thesis_stop", "Reward comparison, stopped at convergence", "§5.1"),
    ("generalization_thesis", "Generalisation to apartment2", "Table 5.1"),
    ("generalization_thesis_stop", "Generalisation, policies stopped at convergence", "Table 5.1"),
    ("random_start_thesis", "Random starts", "Table 5.2"),
    ("ddpg_vs_drqn_thesis", "DDPG against DRQN", "Table 5.3"),
    ("k_tuning_thesis", "Curiosity's novelty distance k and bonus α", "§4.2.4"),
    ("k_tuning_thesis_stop", "Curiosity's k, stopped at convergence", "§4.2.4"),
    (
        "fidelity_ddpg_thesis",
        "Fidelity: the thesis's DDPG, without this project's two additions",
        "§5.1",
    ),
    ("fidelity_rbpf", "Fidelity: the particle filter and noise in the loop", "§5.1"),
]
#: Shorter budgets and checks: the appendix.
APPENDIX = [
    ("reward_comparison_thesis_176k", "Reward comparison", "§5.1"),
    ("generalization_thesis_176k", "Generalisation to apartment2", "Table 5.1"),
    ("random_start_thesis_176k", "Random starts", "Table 5.2"),
    ("ddpg_vs_drqn_thesis_176k", "DDPG against DRQN", "Table 5.3"),
    ("ddpg_vs_drqn_idle_thesis_176k", "DRQN baseline with a cost on standing still", "—"),
    ("k_tuning_thesis_176k", "Curiosity's novelty distance k", "§4.2.4"),
    ("reward_comparison", "Reward comparison", "§5.1"),
    ("generalization", "Generalisation to apartment2", "Table 5.1"),
    ("random_start", "Random starts", "Table 5.2"),
    ("ddpg_vs_drqn", "DDPG against DRQN", "Table 5.3"),
    ("k_tuning_grid", "Curiosity's k and α grid", "§4.2.4"),
    ("thesis_budget_ddpg_curiosity_maze", "One curiosity run on maze", "§5.1"),
    ("thesis_budget_ddpg_curiosity_maze_r3", "The same run on another host", "§5.1"),
    ("repeats", "Repeat checks: one seed run twice", "—"),
]
NAMES = {
    "ddpg_curiosity": "curiosity",
    "ddpg_oracle": "oracle",
    "ddpg_infogain": "information gain",
    "ddpg_baseline": "baseline",
    "drqn_oracle": "DRQN oracle",
    "drqn_infogain": "DRQN information gain",
    "frontier": "frontier",
}
REWARDS = ["ddpg_curiosity", "ddpg_infogain", "ddpg_oracle", "ddpg_baseline"]
PLACEHOLDER = re.compile(r"\{\{([^{}]+)\}\}")
#: Where the thesis's numbers are typed in, relative to ``analysis/``.
THESIS_FILE = "../mapexplore/analysis/thesis.py"
#: From this many seeds a spread is a bootstrap interval, below it the range.
MIN_SEEDS_FOR_CI = 5
CI_LEVEL = 95


def _fmt(x: float, digits: int = 3) -> str:
    return f"{x:.{digits}f}"


def _int(x: float) -> str:
    return f"{int(round(x)):,}"


def spread(values, fmt: Callable[[float], str] = _fmt) -> str:
    """``mean (min–max)`` of per-seed values, the range named where there are fewer than 5;
    ``mean [95 % bootstrap CI]`` from 5 seeds up."""
    v = pd.Series(list(values), dtype=float).dropna()
    if v.empty:
        return "—"
    if len(v) == 1:
        return fmt(v.iloc[0])
    if len(v) < MIN_SEEDS_FOR_CI:
        return f"{fmt(v.mean())} (range {fmt(v.min())}–{fmt(v.max())})"
    import numpy as np

    rng = np.random.default_rng(0)
    means = rng.choice(v.to_numpy(), (2000, len(v))).mean(axis=1)
    tail = (1 - CI_LEVEL / 100) / 2
    lo, hi = np.quantile(means, [tail, 1 - tail])
    return f"{fmt(v.mean())} ({CI_LEVEL} % CI {fmt(lo)}–{fmt(hi)})"


@dataclass
class Finding:
    """One row of the findings table."""

    claim: str
    thesis: str
    ours: str
    verdict: str
    source: str  # the results file, relative to analysis/
    study: str  # the study folder the row's page is


def _runs(results: Path, study: str) -> pd.DataFrame:
    return pd.read_csv(results / study / "runs.csv")


def _maze_test(results: Path) -> list[Finding]:
    """Fig. 5.2a: the test from the training start on maze after training at the thesis's
    budget, each reward: completeness and episodes at C."""
    runs = _runs(results, "reward_comparison_thesis")
    rows = []
    for method in REWARDS:
        r = runs[(runs.method == method) & (runs.trained_on == "maze")]
        ref = thesis.reported_test(method, "maze")
        at_c = (r.eval_success_rate * r.eval_episodes).round().sum()
        ours = f"{spread(r.eval_map_completeness)}; {int(at_c)}/{int(r.eval_episodes.sum())} at C"
        want = ref["success"] > 0.5
        seeds_at_c = (r.eval_success_rate >= 0.5).sum()
        if want:
            verdict = (
                "holds"
                if seeds_at_c == len(r)
                else "in direction only"
                if seeds_at_c
                else "does not hold"
            )
        else:
            verdict = "holds" if seeds_at_c == 0 else "does not hold"
        thesis_cell = f"{_fmt(ref['completeness'])}; {'all' if want else 'none'} at C"
        claim = f"{NAMES[method]} {'maps' if want else 'does not map'} maze (test from the start)"
        rows.append(
            Finding(
                claim,
                thesis_cell,
                ours,
                verdict,
                "results/reward_comparison_thesis/runs.csv",
                "reward_comparison_thesis",
            )
        )
    return rows


def _rule_part(method: str, met: pd.Series, runs: int) -> tuple[tuple[int, float], str]:
    """An arm's convergence cell from the frames at which its runs met the rule (``met``,
    one per run that did) out of ``runs``: ``(runs meeting it, mean frame)`` for
    :func:`_first_verdict`, and ``name k/n at <spread>``."""
    where = f" at {spread(met, _int)}" if len(met) else ""
    first = (len(met), met.mean() if len(met) else float("inf"))
    return first, f"{NAMES[method]} {len(met)}/{runs}{where}"


def _convergence(results: Path) -> Finding:
    """Fig. 5.1c: curiosity meets the convergence rule first on maze."""
    stop = _runs(results, "reward_comparison_thesis_stop")
    stop = stop[stop.trained_on == "maze"]
    full = pd.read_csv(results / "reward_comparison_thesis" / "convergence.csv")
    parts, firsts = [], {}
    for method in REWARDS:
        r = stop[(stop.method == method)]
        met = r[r.stopped_at_convergence.astype(str) == "True"]
        if r.empty:
            f = full[(full.method == method) & (full.trained_on == "maze")]
            n_runs, n_met = int(f.runs.sum()), int(f.converged_once_runs.sum())
            parts.append(f"{NAMES[method]} {n_met}/{n_runs} (400k-frame runs)")
            continue
        firsts[method], part = _rule_part(method, met.frames, len(r))
        parts.append(part)
    ref = [f"{NAMES[m]} {_int(thesis.convergence(m, 'maze'))}" for m in REWARDS[:3]]
    verdict = _first_verdict(firsts)
    return Finding(
        "curiosity converges first on maze (runs stopped at convergence, the frames at which "
        "they stop)",
        "; ".join(ref) + "; baseline never",
        "; ".join(parts),
        verdict,
        "results/reward_comparison_thesis_stop/runs.csv",
        "reward_comparison_thesis_stop",
    )


def _first_convergence_per_run(results: Path, study: str, plan: str) -> pd.DataFrame:
    """Per learning run of ``study`` trained on ``plan``: its method and the first frame at
    which its last 10 training episodes all reached C (``nan`` if they never did), read
    from the run's episodes file."""
    from mapexplore.analysis.load import record_name
    from mapexplore.analysis.tables import first_convergence_step

    runs = _runs(results, study)
    runs = runs[(runs.trained_on == plan) & (runs.algo != "frontier")]
    rows = []
    for run in runs.itertuples():
        e = pd.read_csv(results / study / "episodes" / f"{record_name(str(run.run))}.csv")
        step = first_convergence_step(e[e.phase == "train"])
        rows.append({"method": run.method, "seed": run.seed, "first": step})
    return pd.DataFrame(rows)


def _convergence_full(results: Path) -> Finding:
    """Fig. 5.1c at the headline's seeds: the 400k-frame runs on maze, each run's first frame
    at which the convergence rule is met (the frame at which a stopped run would stop)."""
    study = "reward_comparison_thesis"
    per_run = _first_convergence_per_run(results, study, "maze")
    parts, firsts = [], {}
    for method in REWARDS:
        r = per_run[per_run.method == method]
        firsts[method], part = _rule_part(method, r["first"].dropna(), len(r))
        parts.append(part)
    ref = [f"{NAMES[m]} {_int(thesis.convergence(m, 'maze'))}" for m in REWARDS[:3]]
    return Finding(
        "curiosity converges first on maze (400k-frame runs meeting the rule, the first "
        "frame each does)",
        "; ".join(ref) + "; baseline never",
        "; ".join(parts),
        _first_verdict(firsts),
        f"results/{study}/episodes",
        study,
    )


def _first_verdict(firsts: dict[str, tuple[int, float]]) -> str:
    """Curiosity first: it meets the rule in the most runs and, on average, soonest (holds);
    one of the two (in direction only); neither (does not hold)."""
    most = max(n for n, _ in firsts.values())
    soonest = min(step for _, step in firsts.values())
    n, step = firsts["ddpg_curiosity"]
    hits = int(n == most) + int(step == soonest)
    return ["does not hold", "in direction only", "holds"][hits]


def _apartment_convergence(results: Path) -> Finding:
    """Fig. 5.4d: curiosity meets the convergence rule first on apartment (full-budget runs:
    the first frame at which each meets it)."""
    study = "reward_comparison_thesis"
    c = pd.read_csv(results / study / "convergence.csv")
    c = c[c.trained_on == "apartment"].set_index("method")
    firsts, parts = {}, []
    for method in REWARDS:
        row = c.loc[method]
        n, step = int(row.converged_once_runs), row.first_convergence_step_mean
        firsts[method] = (n, step if n else float("inf"))
        at = f" at {_int(step)} (mean)" if n else ""
        parts.append(f"{NAMES[method]} {n}/{int(row.runs)}{at}")
    ref = [f"{NAMES[m]} {_int(thesis.convergence(m, 'apartment'))}" for m in REWARDS[:3]]
    return Finding(
        "curiosity converges first on apartment (runs meeting the rule, mean first frame)",
        "; ".join(ref) + "; baseline never",
        "; ".join(parts),
        _first_verdict(firsts),
        f"results/{study}/convergence.csv",
        study,
    )


def _apartment_order(results: Path) -> Finding:
    """§5.1.2: on apartment, from the training start: curiosity > information gain > oracle >
    baseline."""
    runs = _runs(results, "reward_comparison_thesis")
    means, cells = {}, []
    for method in REWARDS:
        r = runs[(runs.method == method) & (runs.trained_on == "apartment")]
        means[method] = r.eval_map_completeness
        cells.append(f"{NAMES[method]} {spread(r.eval_map_completeness)}")
    order = sorted(REWARDS, key=lambda m: -means[m].mean())
    apart = all(means[a].min() > means[b].max() for a, b in itertools.pairwise(REWARDS))
    verdict = (
        "holds"
        if order == REWARDS and apart
        else "in direction only"
        if order == REWARDS
        else "does not hold"
    )
    ref = "; ".join(
        f"{NAMES[m]} {_fmt(thesis.reported_test(m, 'apartment')['completeness'], 2)}"
        for m in REWARDS
    )
    return Finding(
        "on apartment the rewards map in the order curiosity > information gain > "
        "oracle > baseline (Env1: the test from the training start)",
        ref,
        "; ".join(cells),
        verdict,
        "results/reward_comparison_thesis/runs.csv",
        "reward_comparison_thesis",
    )


def _first_start_tests(results: Path, study: str) -> pd.DataFrame:
    """Per run: completeness of the transfer tests on each plan from that plan's first start."""
    from mapexplore.floorplan import load_floorplan

    first = {p: load_floorplan(p).starts[0].name for p in ("apartment", "apartment2")}
    rows = []
    for f in sorted((results / study / "episodes").glob("*.csv")):
        e = pd.read_csv(f)
        e = e[(e.phase == "eval") & (e.eval_set == "transfer")]
        for plan, start in first.items():
            t = e[(e.floorplan == plan) & (e.start == start)]
            if len(t):
                rows.append(
                    {"run": f.stem, "plan": plan, "completeness": t.map_completeness.mean()}
                )
    return pd.DataFrame(rows)


def _generalisation(results: Path) -> Finding:
    """Table 5.1: the stopped policies map a little less of apartment2 than of apartment, each
    from its first start (the thesis's Env1 and Env2)."""
    study = "generalization_thesis_stop"
    t = _first_start_tests(results, study)
    wide = t.pivot_table(index="run", columns="plan", values="completeness")
    gap = wide["apartment2"] - wide["apartment"]
    lose = int((gap < 0).sum())
    verdict = "holds" if lose == len(gap) else "in direction only" if lose else "does not hold"
    refs = [thesis.generalization(m, "apartment", "apartment2") for m in REWARDS[:3]]
    ref_gaps = [r["completeness_env2"] - r["completeness_env1"] for r in refs]
    return Finding(
        "a policy that maps apartment maps a little less of apartment2 (Env2 − Env1, each "
        "from its plan's first start, policies stopped at convergence)",
        f"{_fmt(min(ref_gaps))} to {_fmt(max(ref_gaps))}",
        f"{spread(gap)}; {lose}/{len(gap)} runs lose",
        verdict,
        f"results/{study}/episodes",
        study,
    )


def _random_starts(results: Path) -> Finding:
    """Table 5.2: uniform random starts map more of apartment2 than the fixed start."""
    study = "random_start_thesis"
    table = pd.read_csv(results / study / "random_starts.csv").set_index("train_start")
    fixed, uniform = table.loc["first"], table.loc["uniform"]
    diff = uniform.completeness_env2 - fixed.completeness_env2
    apart = uniform.completeness_env2_ci_low > fixed.completeness_env2_ci_high
    verdict = "holds" if apart else "in direction only" if diff > 0 else "does not hold"
    ref = f"{_fmt(fixed.thesis_completeness_env2)} → {_fmt(uniform.thesis_completeness_env2)}"
    ours = (
        f"{_fmt(fixed.completeness_env2)} (range {_fmt(fixed.completeness_env2_ci_low)}–"
        f"{_fmt(fixed.completeness_env2_ci_high)}) → {_fmt(uniform.completeness_env2)} (range "
        f"{_fmt(uniform.completeness_env2_ci_low)}–{_fmt(uniform.completeness_env2_ci_high)})"
    )
    return Finding(
        "random starts help on apartment2 (fixed → uniform start, four starts)",
        ref,
        ours,
        verdict,
        f"results/{study}/random_starts.csv",
        study,
    )


def _drqn(results: Path) -> Finding:
    """Table 5.3 / Fig. 5.1c: DRQN meets the convergence rule sooner than DDPG on maze."""
    study = "ddpg_vs_drqn_thesis"
    c = pd.read_csv(results / study / "convergence.csv").set_index("method")
    cells, firsts = [], {}
    for m in ("drqn_oracle", "ddpg_oracle", "drqn_infogain", "ddpg_infogain"):
        if m not in c.index:
            continue
        row = c.loc[m]
        step = row.first_convergence_step_mean
        firsts[m] = step
        at = f" at {_int(step)} (mean)" if pd.notna(step) else ""
        cells.append(f"{NAMES.get(m, m)} {int(row.converged_once_runs)}/{int(row.runs)}{at}")
    sooner = [
        pd.notna(firsts.get(d)) and (pd.isna(firsts.get(p)) or firsts[d] < firsts[p])
        for d, p in (("drqn_oracle", "ddpg_oracle"), ("drqn_infogain", "ddpg_infogain"))
    ]
    verdict = "holds" if all(sooner) else "in direction only" if any(sooner) else "does not hold"
    ref = "; ".join(
        f"{NAMES[m]} {_int(thesis.convergence(m, 'maze'))}"
        for m in ("drqn_oracle", "ddpg_oracle", "drqn_infogain", "ddpg_infogain")
    )
    return Finding(
        "DRQN meets the convergence rule on maze sooner than DDPG (runs, mean frames)",
        ref,
        "; ".join(cells),
        verdict,
        f"results/{study}/convergence.csv",
        study,
    )


def _frontier(results: Path) -> Finding:
    """§5.1: frontier exploration maps maze."""
    runs = _runs(results, "reward_comparison_thesis")
    r = runs[(runs.method == "frontier") & (runs.trained_on == "maze")]
    at_c = (r.eval_success_rate * r.eval_episodes).round().sum()
    verdict = "holds" if at_c == r.eval_episodes.sum() else "does not hold"
    return Finding(
        "frontier exploration maps maze",
        "maps it",
        f"{spread(r.eval_map_completeness)}; {int(at_c)}/{int(r.eval_episodes.sum())} at C",
        verdict,
        "results/reward_comparison_thesis/runs.csv",
        "reward_comparison_thesis",
    )


def _fidelity_ddpg(results: Path) -> Finding | None:
    """§5.1 with the thesis's own DDPG (no multi-step targets, no pre-activation penalty):
    curiosity learns maze; fewer than 3 seeds is not settled."""
    study = "fidelity_ddpg_thesis"
    if not (results / study / "runs.csv").is_file():
        return None
    r = _runs(results, study)
    met = r[r.stopped_at_convergence.astype(str) == "True"]
    at_c = int((r.eval_success_rate * r.eval_episodes).round().sum())
    ours = (
        f"{len(met)}/{len(r)} runs meet the rule, at {spread(met.frames, _int)}; test "
        f"{spread(r.eval_map_completeness)}, {at_c}/{int(r.eval_episodes.sum())} at C"
    )
    if len(r) < 3:
        verdict = "not settled"
    else:
        verdict = (
            "holds"
            if at_c == r.eval_episodes.sum()
            else "in direction only"
            if at_c
            else "does not hold"
        )
    ref = thesis.reported_test("ddpg_curiosity", "maze")
    return Finding(
        "the thesis's own DDPG with curiosity learns maze (`algo=ddpg_thesis`)",
        f"converges at {_int(thesis.convergence('ddpg_curiosity', 'maze'))}; test "
        f"{_fmt(ref['completeness'])}, all at C",
        ours,
        verdict,
        f"results/{study}/runs.csv",
        study,
    )


def _fidelity_rbpf(results: Path) -> Finding | None:
    """§5.1 with the thesis's SLAM and noise in the loop (``slam=rbpf``, lidar and odometry
    noise): curiosity meets the convergence rule on maze before the oracle. Not settled
    while an arm has fewer than 3 seeds."""
    study = "fidelity_rbpf"
    if not (results / study / "runs.csv").is_file():
        return None
    r = _runs(results, study)
    arms = ["ddpg_curiosity", "ddpg_oracle"]
    parts, firsts = [], {}
    for method in arms:
        a = r[r.method == method]
        if a.empty:
            parts.append(f"{NAMES[method]}: no runs yet")
            continue
        met = a[a.stopped_at_convergence.astype(str) == "True"]
        firsts[method], part = _rule_part(method, met.frames, len(a))
        at_c = int((a.eval_success_rate * a.eval_episodes).round().sum())
        parts.append(
            f"{part}; test {spread(a.eval_map_completeness)}, "
            f"{at_c}/{int(a.eval_episodes.sum())} at C"
        )
    settled = all((r.method == m).sum() >= 3 for m in arms)
    ref = [f"{NAMES[m]} {_int(thesis.convergence(m, 'maze'))}" for m in arms]
    return Finding(
        "curiosity converges on maze before the oracle with the particle filter and sensor "
        "noise in the loop (`slam=rbpf`; runs meeting the rule, frames)",
        "; ".join(ref),
        "; ".join(parts),
        _first_verdict(firsts) if settled else "not settled",
        f"results/{study}/runs.csv",
        study,
    )


def findings(results: Path) -> list[Finding]:
    """Every row of the findings table, computed from ``results``."""
    return [
        _convergence_full(results),
        _convergence(results),
        *_maze_test(results),
        *[f for f in [_fidelity_ddpg(results), _fidelity_rbpf(results)] if f is not None],
        _apartment_convergence(results),
        _apartment_order(results),
        _generalisation(results),
        _random_starts(results),
        _drqn(results),
        _frontier(results),
    ]


def findings_table(results: Path) -> str:
    head = "| thesis claim | thesis | ours | verdict |\n| --- | --- | --- | --- |\n"
    lines = []
    for f in findings(results):
        page = f"results/{f.study}/README.md"
        ref = f"[{f.thesis}]({THESIS_FILE})"
        lines.append(f"| {f.claim} | {ref} | [{f.ours}]({f.source}) | [{f.verdict}]({page}) |")
    return head + "\n".join(lines) + "\n"


# ---------------------------------------------------------------------- study pages
def _budget(results: Path, study: str) -> str:
    """The budget line of a study, from its runs: frames per run, T, seeds, the stop rule."""
    path = results / study / "runs.csv"
    if not path.is_file():
        return "see its files"
    r = pd.read_csv(path)
    learn = r[r.algo != "frontier"] if "algo" in r else r
    learn = learn if len(learn) else r
    column = lambda k: learn[k] if k in learn else pd.Series(dtype=object)  # noqa: E731
    parts = []
    frames = sorted({int(x) for x in column("frames_budget").dropna()})
    if frames:
        parts.append(f"{'/'.join(f'{x:,}' for x in frames)} frames")
    steps = sorted({int(x) for x in column("max_steps").dropna()})
    if steps:
        parts.append(f"T = {'/'.join(map(str, steps))}")
    keys = [k for k in ("method", "trained_on") if k in learn]
    if keys and "seed" in learn:
        seeds = learn.groupby(keys).seed.nunique()
        lo, hi = seeds.min(), seeds.max()
        parts.append(f"{lo} seed{'s' if hi > 1 else ''}" if lo == hi else f"{lo}–{hi} seeds")
    if column("stopped_at_convergence").astype(str).eq("True").any():
        parts.append("stopped at convergence")
    return ", ".join(parts) or "see its files"


#: Headings of the tables that need more than their file name.
TABLE_TITLES = {
    "generalization": "generalisation from every start of each plan (the four-start figure)",
    "random_starts": "random starts, from every start of each plan",
}


def _table(path: Path) -> str | None:
    """A results CSV as Markdown; below 5 seeds its interval columns are named ranges (with
    fewer seeds than that the notebook's bootstrap interval is the seeds' range) and its IQM,
    which then equals the mean, is left out. ``None`` for an empty table."""
    from mapexplore.analysis.tables import to_markdown

    table = pd.read_csv(path)
    if table.empty:
        return None
    if "runs" in table and table["runs"].max() < MIN_SEEDS_FOR_CI:
        table = table.drop(columns=[c for c in table.columns if c.endswith("_iqm")])
        table = table.rename(
            columns=lambda c: c.replace("_ci_low", "_range_low").replace("_ci_high", "_range_high")
        )
    return to_markdown(table).strip()


def first_start_table(results: Path, study: str) -> str | None:
    """Env1 and Env2 as the thesis defines them: each plan's test from its first start, per
    method (the mean over runs, with their range)."""
    t = _first_start_tests(results, study)
    if t.empty:
        return None
    t["method"] = t.run.str.extract(r"method-([a-z_]+?)_seed", expand=False)
    rows = []
    for method, g in t.groupby("method"):
        wide = g.pivot_table(index="run", columns="plan", values="completeness")
        if not {"apartment", "apartment2"} <= set(wide.columns):
            continue
        gap = wide["apartment2"] - wide["apartment"]
        ref = thesis.generalization(method, "apartment", "apartment2") or {}
        rows.append(
            {
                "method": method,
                "runs": len(wide),
                "env1_apartment": spread(wide["apartment"]),
                "env2_apartment2": spread(wide["apartment2"]),
                "env2_minus_env1": spread(gap),
                "thesis_env1": ref.get("completeness_env1", ""),
                "thesis_env2": ref.get("completeness_env2", ""),
            }
        )
    from mapexplore.analysis.tables import to_markdown

    return to_markdown(pd.DataFrame(rows)).strip() if rows else None


def study_page(results: Path, study: str, title: str, section: str) -> str:
    """``results/<study>/README.md``: the budget in the heading, every table and figure."""
    folder = results / study
    lines = [
        f"# {title}: {_budget(results, study)}",
        "",
        f"Thesis: {section}. "
        "Commands, commits and hosts: [COMMANDS.md](COMMANDS.md). Spreads are over seeds.",
        "",
    ]
    if (folder / "episodes").is_dir() and study.startswith(("generalization", "random_start")):
        first = first_start_table(results, study)
        if first:
            lines += [
                "## Env1 and Env2 as the thesis defines them: each plan from its first start",
                "",
                first,
                "",
            ]
    for csv in sorted(folder.glob("*.csv")):
        if csv.stem in ("sweep_index",):
            continue
        table = _table(csv)
        if table:
            lines += [f"## {TABLE_TITLES.get(csv.stem, csv.stem.replace('_', ' '))}", "", table, ""]
    figures = sorted(folder.glob("*.png"))
    if figures:
        lines += ["## Figures", ""]
        lines += [f"![{f.stem.replace('_', ' ')}]({f.name})" for f in figures]
        lines.append("")
    return "\n".join(lines)


def _study_list(results: Path, studies) -> str:
    lines = []
    for study, title, section in studies:
        if (results / study).is_dir():
            lines.append(
                f"* [{title}](results/{study}/README.md) ({section}): {_budget(results, study)}"
            )
        else:
            lines.append(f"* {title} ({section}): not run yet")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------- the page
def _number(value) -> str:
    if isinstance(value, int) and not isinstance(value, bool):
        return f"{value:,}" if abs(value) >= 10_000 else str(value)
    return str(value)


def _conf(root: Path, spec: str) -> str:
    file, key = spec.split(":", 1)
    value = yaml.safe_load((root / "conf" / file).read_text())
    for k in key.split("."):
        value = value[k]
    return _number(value)


def _cfg(root: Path, key: str, _cache: dict = {}) -> str:  # noqa: B006 - one composition per build
    """``key`` of the app's config at ``budget=thesis``, interpolations resolved."""
    if root not in _cache:
        from hydra import compose, initialize_config_dir

        from mapexplore.config import register_resolvers

        register_resolvers()
        with initialize_config_dir(config_dir=str(root / "conf"), version_base="1.3"):
            _cache[root] = compose("config", overrides=["budget=thesis"])
    from omegaconf import OmegaConf

    return _number(OmegaConf.select(_cache[root], key))


def _seeds(results: Path, arg: str) -> str:
    """Seeds per learning arm of ``STUDY`` or, for ``STUDY:PLAN``, of its arms trained on
    ``PLAN``."""
    study, _, plan = arg.partition(":")
    r = pd.read_csv(results / study / "runs.csv")
    r = r[r.trained_on == plan] if plan else r
    n = r[r.algo != "frontier"].groupby(["method", "trained_on"]).seed.nunique()
    if n.empty:
        raise SystemExit(f"error: {{{{seeds:{arg}}}}}: no learning runs in {study}/runs.csv")
    return str(n.min()) if n.min() == n.max() else f"{n.min()}–{n.max()}"


def build(template: Path, results: Path, root: Path) -> str:
    """The main page: ``template`` with every placeholder filled from the results."""

    def fill(m: re.Match) -> str:
        name = m.group(1)
        if name == "findings":
            return findings_table(results)
        if name == "studies":
            return _study_list(results, STUDIES)
        if name == "appendix":
            return _study_list(results, APPENDIX)
        kind, _, arg = name.partition(":")
        if kind == "conf":
            return _conf(root, arg)
        if kind == "cfg":
            return _cfg(root, arg)
        if kind == "seeds":
            return _seeds(results, arg)
        if kind == "const":
            return str({"min_seeds_for_ci": MIN_SEEDS_FOR_CI, "ci_level": CI_LEVEL}[arg])
        raise SystemExit(f"error: unknown placeholder {{{{{name}}}}} in {template}")

    return PLACEHOLDER.sub(fill, template.read_text())


def pages(results: Path) -> dict[Path, str]:
    """Every study page by its path."""
    out = {}
    for study, title, section in STUDIES + APPENDIX:
        if (results / study).is_dir():
            out[results / study / "README.md"] = study_page(results, study, title, section)
    return out


#: Digits a template may type: thesis references (§5.1.2, Fig. 5.2a, Table 5.1, eq. 4.1),
#: names (apartment2) and anything in backticks or a link target.
ALLOWED = re.compile(
    r"`[^`]*`|\]\([^)]*\)|\{\{[^{}]*\}\}|(§|Fig\.|Figs\.|Table|Tables|eq\.|Algorithm|Chapter)"
    r"\s?[\d.]+[a-z]?(\s?[–-]\s?[\d.]+[a-z]?)?|apartment2|Env[12]|3D|2D"
)


def typed_numbers(template_text: str) -> list[str]:
    """Numbers the template types outside the allowed places (should be none)."""
    return re.findall(r"\d[\d.,]*", ALLOWED.sub("", template_text))
