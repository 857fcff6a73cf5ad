"""Read any ``runs/`` tree into tidy pandas frames.

A *run* is a directory holding ``episodes.csv`` (a single run, or one job of a sweep). For
each run the loader joins config columns from its Hydra files (``.hydra/config.yaml`` and the
group choices in ``.hydra/hydra.yaml``) onto every episode row, reads ``summary.json`` and the
sweep's ``job_status.json`` when present. Broken runs (an unreadable or column-less
``episodes.csv``, an unreadable config) are skipped and listed in :attr:`Runs.skipped`, never
a crash; a path with no runs at all raises :class:`NoRunsError`.

A *results folder* (what ``python -m mapexplore.analysis --out DIR`` writes: ``runs.csv`` plus
each run's records under ``episodes/``, ``trajectories/`` and ``maps/``, see
:func:`export_records`) loads like the runs tree it came from, so a study run in pieces on
machines that do not share ``runs/`` still gets one analysis. A run found in a runs tree wins
over its copy in a results folder.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd
import yaml

from mapexplore.errors import NoRunsError
from mapexplore.records import BASE_COLUMNS

#: Config columns joined onto every row: column name -> dotted key of the job's config.
CONFIG_KEYS = {
    "algo": "algo.name",
    "trained_on": "env.floorplan",
    "train_start": "env.start",
    "seed": "seed",
    "study": "study",
    "budget": "budget.name",
    "frames_budget": "budget.frames",
    "max_steps": "episode.max_steps",
    "threshold": "episode.completeness_threshold",
    "curiosity_k": "reward.terms.curiosity.k",
    "curiosity_alpha": "reward.terms.curiosity.alpha",
    "idle_weight": "reward.terms.idle.weight",
    "time_penalty_weight": "reward.terms.time_penalty.weight",
}
#: Weights of the reward terms that are added to a reward from the command line
#: (``+reward.terms.idle.weight=...``): a run without the term has weight 0.
ADDED_TERMS = ["idle_weight", "time_penalty_weight"]
#: Hydra group choices joined as columns (``reward`` becomes ``reward_structure``: the
#: episode rows' ``reward`` is the episode's reward).
CHOICES = {"reward": "reward_structure", "method": "method", "slam": "slam"}


#: Where a results folder keeps a run's records: the run directory's file -> (folder, suffix).
RECORDS = {
    "episodes.csv": ("episodes", ".csv"),
    "eval_trajectories.csv": ("trajectories", ".csv.gz"),
    "best_eval_map.png": ("maps", ".png"),
}


def record_name(run: str) -> str:
    """The file name a results folder gives a run's records (``a=1,b=2`` -> ``a-1_b-2``)."""
    return run.replace("/", "__").replace(",", "_").replace("=", "-")


def is_results_folder(root: Path) -> bool:
    return (root / "runs.csv").is_file() and (root / "episodes").is_dir()


@dataclass
class Runs:
    """Everything loaded from one or more ``runs/`` trees.

    Attributes:
        episodes: One row per episode (the ``episodes.csv`` contract) plus ``run`` (the run
            directory relative to its root), ``sweep`` and the config columns.
        runs: One row per run: config columns, ``status`` and ``summary.json``'s scalars.
        skipped: ``(path, reason)`` for every run that could not be read.
    """

    episodes: pd.DataFrame
    runs: pd.DataFrame
    skipped: list[tuple[str, str]] = field(default_factory=list)
    roots: list[Path] = field(default_factory=list)
    #: Runs read from a results folder: run -> that folder.
    kept: dict[str, Path] = field(default_factory=dict)

    def run_dir(self, run: str) -> Path:
        """The directory of run ``run`` (as in the ``run`` column): below a root, or a root
        itself (a run directory given on its own is named by its folder)."""
        for root in self.roots:
            if (root / run).is_dir():
                return root / run
        for root in self.roots:
            if root.name == run and (root / "episodes.csv").is_file():
                return root
        raise KeyError(run)

    def record(self, run: str, name: str) -> Path | None:
        """Run ``run``'s file ``name`` (``eval_trajectories.csv``, ``best_eval_map.png``,
        ``episodes.csv``) wherever it is kept, or None when it is not."""
        if run in self.kept:
            folder, suffix = RECORDS[name]
            path = self.kept[run] / folder / f"{record_name(run)}{suffix}"
        else:
            try:
                path = self.run_dir(run) / name
            except KeyError:
                return None
        return path if path.is_file() else None

    def trajectories(self) -> pd.DataFrame:
        """Every kept test pose (``eval_trajectories.csv`` of each run, with ``run``), one
        row per step; empty when no run kept its poses."""
        frames = []
        for run in self.runs["run"]:
            path = self.record(run, "eval_trajectories.csv")
            if path is None:
                continue
            try:
                t = pd.read_csv(path)
            except Exception:
                continue
            if "floorplan" not in t.columns:
                continue
            t["run"] = run
            frames.append(t)
        return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def _select(data: dict, dotted: str):
    node = data
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def _config(run_dir: Path) -> dict:
    """The job's resolved config (interpolations resolved where they can be)."""
    from omegaconf import OmegaConf

    from mapexplore.config import register_resolvers

    path = run_dir / ".hydra" / "config.yaml"
    if not path.is_file():
        return {}
    register_resolvers(schema=False)  # resolvers only: no compose here
    cfg = OmegaConf.load(path)
    try:
        return OmegaConf.to_container(cfg, resolve=True)
    except Exception:  # an interpolation this process cannot resolve: keep it unresolved
        return OmegaConf.to_container(cfg, resolve=False)


def _choices(run_dir: Path) -> dict:
    path = run_dir / ".hydra" / "hydra.yaml"
    if not path.is_file():
        return {}
    data = yaml.safe_load(path.read_text()) or {}
    return ((data.get("hydra") or {}).get("runtime") or {}).get("choices") or {}


def _run_columns(run_dir: Path, root: Path) -> dict:
    cfg, choices = _config(run_dir), _choices(run_dir)
    row = {"run": str(run_dir.relative_to(root)) if run_dir != root else run_dir.name}
    row["sweep"] = str(run_dir.parent.relative_to(root)) if run_dir != root else ""
    for col, key in CONFIG_KEYS.items():
        row[col] = _select(cfg, key)
        if isinstance(row[col], list):  # a list of plans: named as its plan source is
            row[col] = "[" + ",".join(str(v) for v in row[col]) + "]"
    _weigh_added_terms(row)
    for key, col in CHOICES.items():
        row[col] = choices.get(key)
    if row["algo"] == "frontier":
        row["reward_structure"] = None
    if row["method"] is None:
        row["method"] = (
            "frontier" if row["algo"] == "frontier" else f"{row['algo']}_{row['reward_structure']}"
        )
    variant = choices.get("algo")  # a preset of an agent (algo=ddpg_thesis is DDPG, as the thesis)
    prefix = f"{row['algo']}_"
    if variant not in (None, row["algo"]) and str(row["method"]).startswith(prefix):
        row["method"] = f"{variant}_{row['method'][len(prefix) :]}"
    return row


def _weigh_added_terms(row: dict) -> None:
    for col in ADDED_TERMS:
        row[col] = 0.0 if row.get(col) is None else float(row[col])


def find_run_dirs(root: Path) -> list[Path]:
    root = Path(root)
    return sorted({p.parent for p in root.rglob("episodes.csv")})


def _episode_rows(path: Path, skipped: list, where: str) -> pd.DataFrame | None:
    try:
        eps = pd.read_csv(path)
    except Exception as exc:
        skipped.append((where, f"unreadable episodes.csv: {exc}"))
        return None
    missing = [c for c in BASE_COLUMNS if c not in eps.columns]
    if missing:
        skipped.append((where, f"episodes.csv lacks columns {missing}"))
        return None
    if "eval_set" not in eps.columns:  # runs written before the column existed
        eps["eval_set"] = eps["phase"].map({"eval": "final", "train": ""})
    eps["eval_set"] = eps["eval_set"].fillna("")
    return eps


def _load_tree(root: Path, episodes: list, runs: list, skipped: list) -> None:
    for run_dir in find_run_dirs(root):
        try:
            cols = _run_columns(run_dir, root)
        except Exception as exc:
            skipped.append((str(run_dir), f"unreadable config: {exc}"))
            continue
        eps = _episode_rows(run_dir / "episodes.csv", skipped, str(run_dir))
        if eps is None:
            continue
        status = {}
        if (run_dir / "job_status.json").is_file():
            try:
                status = json.loads((run_dir / "job_status.json").read_text())
            except ValueError:
                status = {}
        summary = {}
        if (run_dir / "summary.json").is_file():
            try:
                summary = json.loads((run_dir / "summary.json").read_text())
            except ValueError:
                skipped.append((str(run_dir), "summary.json is not valid JSON"))
        for key, value in cols.items():
            eps[key] = value
        episodes.append(eps)
        runs.append(
            {
                **cols,
                "status": status.get("status", "completed" if summary else "unfinished"),
                **{k: v for k, v in summary.items() if not isinstance(v, (dict, list))},
                "episodes": len(eps),
            }
        )


def _load_results(root: Path, episodes: list, runs: list, skipped: list, kept: dict) -> None:
    """The runs of results folder ``root`` not already loaded from a runs tree."""
    try:
        table = pd.read_csv(root / "runs.csv")
    except Exception as exc:
        skipped.append((str(root / "runs.csv"), f"unreadable runs.csv: {exc}"))
        return
    if "run" not in table.columns:
        skipped.append((str(root / "runs.csv"), "runs.csv has no run column"))
        return
    loaded = {row["run"] for row in runs}
    columns = ["run", "sweep", *CONFIG_KEYS, *CHOICES.values()]
    for row in table.astype(object).where(table.notna(), None).to_dict("records"):
        _weigh_added_terms(row)  # runs.csv written before the columns existed
        run = str(row["run"])
        if run in loaded or run in kept:
            continue
        path = root / "episodes" / f"{record_name(run)}.csv"
        if not path.is_file():
            skipped.append((str(path), f"run {run} of runs.csv has no episodes file"))
            continue
        eps = _episode_rows(path, skipped, str(path))
        if eps is None:
            continue
        for key in columns:
            eps[key] = row.get(key)
        episodes.append(eps)
        runs.append({**row, "run": run, "episodes": len(eps)})
        kept[run] = root


def load_runs(*roots: str | Path) -> Runs:
    """Load every run below ``roots`` (directories of single runs, sweeps, or trees of both,
    and results folders; a run in a runs tree wins over its copy in a results folder)."""
    if not roots:
        raise NoRunsError("load_runs needs at least one runs directory")
    episodes, runs, skipped, kept = [], [], [], {}
    paths = [Path(r) for r in roots]
    for root in paths:
        if not root.exists():
            raise NoRunsError(f"{root}: no such directory")
    for root in paths:
        if not is_results_folder(root):
            _load_tree(root, episodes, runs, skipped)
    for root in paths:
        if is_results_folder(root):
            _load_results(root, episodes, runs, skipped, kept)
    if not episodes:
        where = ", ".join(map(str, roots))
        reason = f" ({len(skipped)} broken runs skipped)" if skipped else ""
        raise NoRunsError(f"no runs (no readable episodes.csv) under {where}{reason}")
    return Runs(pd.concat(episodes, ignore_index=True), pd.DataFrame(runs), skipped, paths, kept)


def export_records(runs: Runs, out: Path) -> None:
    """Write each run's records into results folder ``out`` (beside the ``runs.csv`` the
    notebook writes): its ``episodes.csv``, the poses of its final and transfer test episodes
    (what the trajectory figures draw) gzipped, and its best test episode's map."""
    import shutil

    out = Path(out)
    for run in runs.runs["run"]:
        stem = record_name(run)
        for name, (folder, suffix) in RECORDS.items():
            src, dst = runs.record(run, name), out / folder / f"{stem}{suffix}"
            if src is None or (dst.exists() and dst.resolve() == src.resolve()):
                continue
            dst.parent.mkdir(parents=True, exist_ok=True)
            if name != "eval_trajectories.csv" or run in runs.kept:
                shutil.copyfile(src, dst)
                continue
            ep = runs.episodes
            tests = ep[
                (ep["run"] == run)
                & (ep["phase"] == "eval")
                & ep["eval_set"].isin(["final", "transfer"])
            ]
            poses = pd.read_csv(src)
            poses = poses[poses["episode"].isin(tests["episode"])]
            poses.to_csv(dst, index=False, compression={"method": "gzip", "mtime": 0})
