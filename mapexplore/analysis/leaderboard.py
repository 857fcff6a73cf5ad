"""The unseen-plans leaderboard: ``python -m mapexplore.analysis.leaderboard SWEEP... --out DIR``.

Reads the jobs of ``+experiment=unseen_plans`` sweeps (one job per entrant and plan family),
and writes into ``DIR`` (the analysis notebook does the same for every such sweep of its
runs, into ``OUT/unseen_plans/``):

* ``leaderboard.csv`` / ``.md``: per family and entrant, the plans, success at C, mean and
  median path length (m) and actions to C, completeness at T, crash steps and SLAM pose
  error; and, against the reference entrant (nearest frontier) on the plans both mapped,
  the paired ratio of path lengths (sum over sum) with a paired bootstrap 95 % interval
  and the Wilcoxon signed-rank p of the paired differences;
* ``failures.csv``: every episode that did not reach C, with its completeness and reason;
* ``findings.md``: the same in sentences, numbers read from the two tables;
* ``coverage_<family>.png``: mean completeness against distance driven;
* ``ratios_<family>.png``: each entrant's path ratio with its interval, against parity
  and the learned explorer's target of 0.9;
* ``worst_<entrant>_<family>.png``: a sheet of each entrant's eight worst plans (not of
  an entrant's other seeds);
* ``episodes.csv`` (every test episode, with its entrant and family) and
  ``coverage_<family>.csv`` (the curves of the figure): what the board was scored on.

An entrant run with a ``seed`` other than 0 draws its sensor, odometry and SLAM noise anew
and is a row of its own (``nearest_frontier@seed1``): the reference run again under another
noise shows how far the ratios move with the noise alone. Another entrant under seed S is
scored against ``nearest_frontier@seedS`` where the board has it.

A board grows in pieces: a leaderboard folder given among the sweeps brings its entrants
along (their episodes and curves), so a new entrant joins the board without the runs of the
old ones. An entrant of a sweep replaces its copy in a folder. Every episode keeps its
protocol (sensor, SLAM, T, C, split, starts), and a board takes episodes of one only.
"""

from __future__ import annotations

import argparse
import csv
import sys
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from mapexplore.errors import NoRunsError
from mapexplore.sweeps import read_status

REFERENCE = "nearest_frontier"
BOOTSTRAP = 10_000


def _job_config(job: Path) -> tuple[dict, dict]:
    """A job's Hydra settings and its composed config, as it wrote them."""
    hydra = yaml.safe_load((job / ".hydra" / "hydra.yaml").read_text())["hydra"]
    return hydra, yaml.safe_load((job / ".hydra" / "config.yaml").read_text())


def _entrant(hydra: dict, config: dict) -> tuple[str, str | None]:
    """``(entrant, family)`` of a job: its ``algo`` choice (or checkpoint; a tour explorer's
    with its map completion's file: ``completion_tour:<stem>``; run with a seed other than
    0, its sensor, odometry and SLAM noise drawn anew: ``nearest_frontier@seed1``) and plan
    family."""
    entrant = hydra["runtime"]["choices"].get("algo", "?")
    completion = (config.get("algo") or {}).get("completion")
    if completion:  # one tour explorer a completion file
        entrant = f"{entrant}:{Path(str(completion)).stem}"
    if config.get("checkpoint"):  # a run's latest.pt / best.pt by its run, else by its name
        path = Path(str(config["checkpoint"]))
        name = path.parent.name if path.name in ("latest.pt", "best.pt") else path.stem
        entrant = f"checkpoint:{name}"
    if config.get("seed") not in (None, 0):  # another draw of the noise: a row of its own
        entrant = f"{entrant}@seed{config['seed']}"
    family = (config.get("eval") or {}).get("generated_family")
    return entrant, family or str((config.get("env") or {}).get("floorplan"))


def _protocol(hydra: dict, config: dict) -> str:
    """What a job's episodes were measured under: sensor, SLAM, T, C, plans and starts.
    Entrants are compared only under one."""
    env, ev = config.get("env") or {}, config.get("eval") or {}
    lidar = env.get("lidar") or {}

    def num(v) -> str:  # 2.0 and 2 read alike
        return f"{v:g}" if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v)

    return (
        f"lidar {num(lidar.get('max_range'))} m, noise {num(lidar.get('noise_std'))} m, "
        f"slam {hydra['runtime']['choices'].get('slam', '?')}, "
        f"T {num(ev.get('steps_per_m2'))} steps/m², "
        f"C {num((config.get('episode') or {}).get('completeness_threshold'))}, "
        f"{ev.get('generated_split')} split, starts {ev.get('starts')} x{ev.get('repeats')}"
    )


#: The studies whose sweeps are unseen-plans benchmarks (``builtin_plans``: the built-in
#: plans from all their starts, each plan its own "family").
STUDIES = ("unseen_plans", "unseen_plans_smoke", "builtin_plans")


def find_sweeps(*roots: Path) -> list[Path]:
    """The unseen-plans sweep directories under ``roots``: those with a job of a
    :data:`STUDIES` study (the analysis notebook gives each its leaderboard)."""
    found = set()
    for root in roots:
        for config in Path(root).glob("**/.hydra/config.yaml"):
            job = config.parent.parent
            if (job / "episodes.csv").is_file():
                study = (yaml.safe_load(config.read_text()) or {}).get("study")
                if study in STUDIES:
                    found.add(job.parent)
    return sorted(found)


#: What a leaderboard folder keeps of its entrants (see the module docstring).
EPISODES = "episodes.csv"


def is_board(root: Path) -> bool:
    """Whether ``root`` is a folder this module wrote (rather than a sweep)."""
    return (Path(root) / "leaderboard.csv").is_file() and (Path(root) / EPISODES).is_file()


def _load_sweep(root: Path) -> pd.DataFrame:
    frames, skipped = [], []
    for episodes in sorted(Path(root).glob("*/episodes.csv")):
        job = episodes.parent
        if not (job / ".hydra" / "hydra.yaml").is_file():
            continue
        if read_status(job).get("status", "completed") != "completed":
            skipped.append(job.name)  # still running, killed or failed: not a whole entrant
            continue
        hydra, config = _job_config(job)
        entrant, family = _entrant(hydra, config)
        df = pd.read_csv(episodes)
        df = df[df["phase"] == "eval"].assign(
            entrant=entrant, family=family, job=job.name, protocol=_protocol(hydra, config)
        )
        frames.append(df)
    if skipped:
        print(f"{root}: left out, not completed: {', '.join(skipped)}", file=sys.stderr)
    if not frames:
        raise NoRunsError(f"{root}: no completed sweep jobs, and not a leaderboard folder")
    return pd.concat(frames, ignore_index=True)


def load(*roots: Path) -> pd.DataFrame:
    """Every test episode of the sweeps' jobs and the folders' entrants, with its entrant
    and family. ``source`` is where an episode came from: its sweep, whose job folders hold
    the trajectories, or the leaderboard folder that kept it."""
    if not roots:
        raise NoRunsError("no sweeps or leaderboard folders given")
    frames, have = [], set()
    for root in sorted(roots, key=is_board):  # the sweeps first: theirs are the new rows
        board = is_board(root)
        df = (pd.read_csv(Path(root) / EPISODES) if board else _load_sweep(root)).assign(
            source=str(root)
        )
        pairs = pd.Series(list(zip(df.entrant, df.family, strict=True)), index=df.index)
        if not board and (twice := sorted(set(pairs) & have, key=str)):
            raise NoRunsError(f"{root}: {twice[0][0]} on {twice[0][1]} is in another sweep too")
        df = df[~pairs.isin(have)]
        have |= set(pairs)
        frames.append(df)
    df = pd.concat(frames, ignore_index=True)
    _check_protocol(df)
    return df


def _check_protocol(df: pd.DataFrame) -> None:
    """One protocol for every episode of a board: a ratio across two means nothing."""
    if "protocol" not in df.columns:
        df["protocol"] = None
    known = df["protocol"].dropna()
    if known.nunique() > 1:
        one, other = known.iloc[0], known[known != known.iloc[0]].iloc[0]
        a, b = (sorted(set(df.loc[df["protocol"] == p, "source"]))[0] for p in (one, other))
        raise NoRunsError(
            f"the episodes were measured under two protocols, and a board compares entrants "
            f"under one: {a}: {one}; {b}: {other}"
        )
    if len(known) and (missing := sorted(set(df.loc[df["protocol"].isna(), "source"]))):
        print(f"{', '.join(missing)}: its episodes do not record their protocol; taken to "
              f"be that of the others ({known.iloc[0]})", file=sys.stderr)  # fmt: skip


def reference_of(entrant: str, entrants) -> str:
    """The entrant ``entrant`` is scored against: the reference under the same noise seed
    (``nearest_frontier@seed1`` for ``frontier@seed1``) where ``entrants`` hold it, else
    :data:`REFERENCE` (which also scores the reference's own other seeds)."""
    _, at, seed = entrant.partition("@")
    same = f"{REFERENCE}@{seed}"
    return same if at and same != entrant and same in set(entrants) else REFERENCE


def _paired(df: pd.DataFrame, entrant: str, rng: np.random.Generator) -> dict:
    """Path lengths to C of ``entrant`` against its reference (:func:`reference_of`) on the
    plans both mapped."""
    versus = reference_of(entrant, df.entrant.unique())
    mine = df[(df.entrant == entrant) & (df.success == 1)].set_index(["floorplan", "start"])
    ref = df[(df.entrant == versus) & (df.success == 1)].set_index(["floorplan", "start"])
    plans = mine.index.intersection(ref.index)
    out = {"paired_plans": len(plans), "path_ratio": np.nan, "ratio_ci_low": np.nan,
           "ratio_ci_high": np.nan, "wilcoxon_p": np.nan}  # fmt: skip
    if len(plans) == 0 or entrant == REFERENCE:
        return out
    a = mine.loc[plans, "trajectory_length_m"].to_numpy(float)
    b = ref.loc[plans, "trajectory_length_m"].to_numpy(float)
    idx = rng.integers(len(plans), size=(BOOTSTRAP, len(plans)))
    boot = a[idx].sum(axis=1) / b[idx].sum(axis=1)
    out.update(path_ratio=a.sum() / b.sum(), ratio_ci_low=float(np.quantile(boot, 0.025)),
               ratio_ci_high=float(np.quantile(boot, 0.975)))  # fmt: skip
    if len(plans) >= 2 and np.any(a != b):
        from scipy.stats import wilcoxon

        out["wilcoxon_p"] = float(wilcoxon(a, b).pvalue)
    return out


def leaderboard(df: pd.DataFrame, seed: int = 0) -> pd.DataFrame:
    """One row per family and entrant (see the module docstring)."""
    rows = []
    for (family, entrant), g in df.groupby(["family", "entrant"], sort=True):
        done = g[g.success == 1]
        rng = np.random.default_rng(seed)
        rows.append({
            "family": family,
            "entrant": entrant,
            "plans": len(g[["floorplan", "start"]].drop_duplicates()),
            "success_rate": g.success.mean(),
            "failures": int((g.success == 0).sum()),
            "mean_path_to_c_m": done.trajectory_length_m.mean(),
            "median_path_to_c_m": done.trajectory_length_m.median(),
            "mean_actions_to_c": done.actions.mean(),
            "completeness_at_end": g.map_completeness.mean(),
            "crash_steps": g.crash_steps.mean(),
            "pose_error_m": g.pose_error_m.mean(),
            **_paired(df[df.family == family], entrant, rng),
        })  # fmt: skip
    return pd.DataFrame(rows)


def failures(df: pd.DataFrame) -> pd.DataFrame:
    """Every episode that did not reach C: family, entrant, plan, completeness, reason."""
    cols = ["family", "entrant", "floorplan", "map_completeness", "end_reason", "actions"]
    return df[df.success == 0][cols].sort_values(["family", "entrant", "map_completeness"])


def curves(df: pd.DataFrame, family: str, step: float = 0.5) -> pd.DataFrame:
    """Each entrant's mean completeness against distance driven on ``family``'s plans:
    ``entrant``, ``plans``, ``distance_m``, ``completeness``. An entrant from a sweep is
    read from its jobs' trajectories, one from a leaderboard folder from the curves kept
    there; an entrant whose folder kept none has no curve."""
    parts = []
    for (entrant, source), g in df[df.family == family].groupby(["entrant", "source"]):
        if is_board(Path(source)):
            kept = Path(source) / f"coverage_{family}.csv"
            if kept.is_file():
                c = pd.read_csv(kept)
                parts.append(c[c.entrant == entrant])
            continue
        eps = []
        for job in sorted(set(g.job)):
            t = pd.read_csv(Path(source) / job / "eval_trajectories.csv")
            for _, ep in t.groupby(["floorplan", "episode"]):
                d = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(ep.x), np.diff(ep.y)))])
                eps.append((d, ep.map_completeness.to_numpy()))
        grid = np.arange(0.0, max(d[-1] for d, _ in eps) + step, step)
        # an episode's completeness stays at its last value once it has stopped
        mean = np.mean([np.interp(grid, d, c, right=c[-1]) for d, c in eps], axis=0)
        parts.append(pd.DataFrame({"entrant": entrant, "plans": len(eps),
                                   "distance_m": grid, "completeness": mean}))  # fmt: skip
    cols = ["entrant", "plans", "distance_m", "completeness"]
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=cols)


def coverage(df: pd.DataFrame, family: str, out: Path) -> Path:
    """Mean completeness against distance driven, one line per entrant (the entrants
    without a curve are named under the plot; an entrant's other noise seeds are in the
    CSV only); the curves go to ``coverage_<family>.csv``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lines = curves(df, family)
    lines.to_csv(out / f"coverage_{family}.csv", index=False)
    fig, ax = plt.subplots(figsize=(9, 4.5))
    drawn = lines[~lines.entrant.str.contains("@")]  # other noise draws: in the CSV only
    for entrant, c in drawn.groupby("entrant", sort=True):
        ax.plot(c.distance_m, c.completeness, label=f"{entrant} ({c.plans.iloc[0]} plans)")
    missing = sorted(set(df[df.family == family].entrant) - set(lines.entrant))
    ax.set(xlabel="distance driven (m)", ylabel="mean map completeness",
           title=f"unseen {family} plans (test split)")  # fmt: skip
    ax.axhline(0.93, color="grey", ls=":", lw=1)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    note = textwrap.fill("no trajectories kept: " + ", ".join(missing), 110) if missing else ""
    fig.text(0.01, 0.01, note, fontsize=6, va="bottom")
    path = out / f"coverage_{family}.png"
    fig.tight_layout(rect=(0, 0.035 * (note.count("\n") + 1) if note else 0, 1, 1))
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


#: The ratio a learned explorer aims at (docs/explorer.md), drawn on the ratio figures.
TARGET = 0.9
#: The ratio figures' x range; entrants beyond it are drawn at its edge with their value.
RATIO_RANGE = (0.75, 1.5)


def ratios(table: pd.DataFrame, family: str, out: Path) -> list[str]:
    """Each entrant's path ratio to the reference on ``family`` with its 95 % interval,
    shortest first, against parity and :data:`TARGET`; the reference run again under other
    noise (``REFERENCE@seed*``) in grey. Writes ``ratios_<family>.png`` and returns the
    entrants drawn, top to bottom (none: no figure)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = table[(table.family == family) & table.path_ratio.notna()]
    rows = rows.sort_values("path_ratio", kind="stable").reset_index(drop=True)
    if rows.empty:
        return []
    lo, hi = RATIO_RANGE
    fig, ax = plt.subplots(figsize=(7, 1.2 + 0.28 * len(rows)))
    for y, r in rows.iterrows():
        noise = r.entrant.startswith(f"{REFERENCE}@")
        color = "grey" if noise else "C0"
        x = min(max(r.path_ratio, lo), hi)
        ax.plot([max(r.ratio_ci_low, lo), min(r.ratio_ci_high, hi)], [y, y], color=color, lw=2)
        ax.plot(x, y, "o", color=color)
        if r.path_ratio > hi:  # off the scale: its value at the edge
            ax.annotate(f"{r.path_ratio:.2f}", (hi, y), xytext=(-4, 3),
                        textcoords="offset points", ha="right", fontsize=7)  # fmt: skip
    ax.axvline(1.0, color="black", lw=1)
    ax.axvline(
        TARGET, color="C3", ls="--", lw=1, label=f"{TARGET:g}: the learned explorer's target"
    )
    names = [f"{r.entrant} ({r.paired_plans} plans)" for r in rows.itertuples()]
    ax.set_yticks(range(len(rows)), names, fontsize=7)
    ax.invert_yaxis()
    ax.set(xlim=(lo, hi), xlabel=f"mean path to C / {REFERENCE}'s (95 % interval)",
           title=f"{family}: on the plans both mapped")  # fmt: skip
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(out / f"ratios_{family}.png", dpi=120)
    plt.close(fig)
    return list(rows.entrant)


def worst_sheet(df: pd.DataFrame, entrant: str, family: str, out: Path, n: int = 8) -> Path | None:
    """The ``n`` plans ``entrant`` mapped worst (then took longest on) as a contact sheet;
    ``None`` where it has no episode on ``family``."""
    from mapexplore.floorplan import load_floorplan
    from mapexplore.floorplan.generate import contact_sheet

    g = df[(df.entrant == entrant) & (df.family == family)]
    if g.empty:
        return None
    worst = g.sort_values(["map_completeness", "trajectory_length_m"], ascending=[True, False])
    plans = []
    for name in worst.floorplan.head(n):  # a generated plan's name loads it back
        plans.append(load_floorplan(name))
    path = out / f"worst_{entrant.replace(':', '_')}_{family}.png"
    contact_sheet(plans, path, columns=4, cell=220)
    return path


def _noise_floor(table: pd.DataFrame) -> list[str]:
    """Per family with the reference under other seeds, the range of their ratios and its
    farthest from 1: how far a ratio moves when only the noise does (none: no lines)."""
    noise = table[table.entrant.str.startswith(f"{REFERENCE}@") & table.path_ratio.notna()]
    lines = []
    for family, rows in noise.groupby("family", sort=True):
        lo, hi = rows.path_ratio.min(), rows.path_ratio.max()
        seeds = f"{len(rows)} other noise seed" + ("s" if len(rows) > 1 else "")
        off = max(abs(lo - 1), abs(hi - 1))
        lines.append(f"- The noise floor on `{family}`: `{REFERENCE}` under {seeds} gives "
                     f"ratios {lo:.3f} to {hi:.3f}; a ratio within {off:.1%} of 1 does not "
                     f"tell an entrant from the reference.")  # fmt: skip
    return ["", *lines] if lines else []


def findings(table: pd.DataFrame, fails: pd.DataFrame) -> str:
    """The leaderboard in sentences (``findings.md``): per entrant, the plans it mapped to C
    in each family and its path ratio to the reference; the noise floor where the board
    has the reference under other seeds; then every failure of the frontier entrants with
    its reason. Every number comes from ``table`` and ``fails``."""
    lines = ["# What the leaderboard shows", "",
             "Generated by `python -m mapexplore.analysis.leaderboard` from this folder's "
             "`leaderboard.csv` and `failures.csv`.", ""]  # fmt: skip
    for entrant, rows in table.groupby("entrant", sort=False):
        parts = []
        for r in rows.itertuples():
            at = f"{int(round(r.success_rate * r.plans))} of {r.plans} `{r.family}` plans"
            if not pd.isna(r.path_ratio):
                ci = f"{r.ratio_ci_low:.3f}–{r.ratio_ci_high:.3f}"
                versus = reference_of(r.entrant, table.entrant)
                at += f" (path ratio to `{versus}` {r.path_ratio:.3f}, 95 % CI {ci}"
                at += f", on {r.paired_plans} plans)"
            parts.append(at)
        lines.append(f"- `{entrant}` reaches C on " + "; ".join(parts) + ".")
    lines += _noise_floor(table)
    frontier = fails[fails.entrant.isin([REFERENCE, "frontier"])]
    lines += ["", f"The frontier entrants' failures: {len(frontier)}.", ""]
    for r in frontier.itertuples():
        lines.append(f"- `{r.entrant}` on `{r.floorplan}`: {r.end_reason} at completeness "
                     f"{r.map_completeness:.3f} after {r.actions} actions")  # fmt: skip
    return "\n".join(lines) + "\n"


def _markdown(table: pd.DataFrame) -> str:
    cols = list(table.columns)
    fmt = lambda v: f"{v:.3g}" if isinstance(v, float) else str(v)  # noqa: E731
    lines = ["| " + " | ".join(cols) + " |", "|" + " --- |" * len(cols)]
    lines += ["| " + " | ".join(fmt(v) for v in row) + " |" for row in table.itertuples(False)]
    return "\n".join(lines) + "\n"


def write(roots: Path | list[Path], out: Path) -> pd.DataFrame:
    """Everything of the module docstring, from sweeps and leaderboard folders ``roots``
    into ``out`` (which may be one of them)."""
    df = load(*([roots] if isinstance(roots, (str, Path)) else roots))
    out.mkdir(parents=True, exist_ok=True)
    table = leaderboard(df)
    table.to_csv(out / "leaderboard.csv", index=False, quoting=csv.QUOTE_MINIMAL)
    (out / "leaderboard.md").write_text(_markdown(table))
    fails = failures(df)
    fails.to_csv(out / "failures.csv", index=False)
    (out / "findings.md").write_text(findings(table, fails))
    for family in sorted(df.family.dropna().unique()):
        coverage(df, family, out)
        ratios(table, family, out)
        for entrant in sorted(df.entrant.unique()):
            if "@" not in entrant:  # another noise draw of an entrant: no sheet of its own
                worst_sheet(df, entrant, family, out)
    first = ["family", "entrant", "job"]
    df = df.drop(columns="source").sort_values(first, kind="stable")
    df[first + [c for c in df.columns if c not in first]].to_csv(out / EPISODES, index=False)
    return table


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m mapexplore.analysis.leaderboard",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("sweeps", type=Path, nargs="+", metavar="SWEEP",
                        help="sweep directories of +experiment=unseen_plans, or leaderboard "
                        "folders whose entrants to keep")  # fmt: skip
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    try:
        table = write(args.sweeps, args.out)
    except NoRunsError as exc:
        sys.exit(f"error: {exc}")
    print(_markdown(table))


if __name__ == "__main__":
    main()
