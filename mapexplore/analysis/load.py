"""Read any ``runs/`` tree into tidy pandas frames.

A *run* is a directory holding ``episodes.csv`` (a single run, or one job of a sweep). For
each run the loader joins config columns from its Hydra files (``.hydra/config.yaml`` and the
group choices in ``.hydra/hydra.yaml``) onto every episode row, reads ``summary.json`` and the
sweep's ``job_status.json`` when present. Broken runs (an unreadable or column-less
``episodes.csv``, an unreadable config) are skipped and listed in :attr:`Runs.skipped`, never
a crash; a path with no runs at all raises :class:`NoRunsError`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd
import yaml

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
}
#: Hydra group choices joined as columns (``reward`` becomes ``reward_structure``: the
#: episode rows' ``reward`` is the episode's reward).
CHOICES = {"reward": "reward_structure", "method": "method", "slam": "slam"}


class NoRunsError(FileNotFoundError):
    """The path holds no run (no ``episodes.csv`` anywhere below it)."""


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

    def run_dir(self, run: str) -> Path:
        """The directory of run ``run`` (as in the ``run`` column)."""
        for root in self.roots:
            if (root / run).is_dir():
                return root / run
        raise KeyError(run)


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
    register_resolvers()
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
    for key, col in CHOICES.items():
        row[col] = choices.get(key)
    if row["algo"] == "frontier":
        row["reward_structure"] = None
    if row["method"] is None:
        row["method"] = (
            "frontier" if row["algo"] == "frontier" else f"{row['algo']}_{row['reward_structure']}"
        )
    return row


def find_run_dirs(root: Path) -> list[Path]:
    root = Path(root)
    return sorted({p.parent for p in root.rglob("episodes.csv")})


def load_runs(*roots: str | Path) -> Runs:
    """Load every run below ``roots`` (directories of single runs, sweeps, or trees of both)."""
    if not roots:
        raise NoRunsError("load_runs needs at least one runs directory")
    episodes, runs, skipped, paths = [], [], [], []
    for root in map(Path, roots):
        if not root.exists():
            raise NoRunsError(f"{root}: no such directory")
        dirs = find_run_dirs(root)
        paths.append(root)
        for run_dir in dirs:
            try:
                cols = _run_columns(run_dir, root)
            except Exception as exc:
                skipped.append((str(run_dir), f"unreadable config: {exc}"))
                continue
            try:
                eps = pd.read_csv(run_dir / "episodes.csv")
            except Exception as exc:
                skipped.append((str(run_dir), f"unreadable episodes.csv: {exc}"))
                continue
            missing = [c for c in BASE_COLUMNS if c not in eps.columns]
            if missing:
                skipped.append((str(run_dir), f"episodes.csv lacks columns {missing}"))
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
            if "eval_set" not in eps.columns:  # runs written before the column existed
                eps["eval_set"] = eps["phase"].map({"eval": "final", "train": ""})
            eps["eval_set"] = eps["eval_set"].fillna("")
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
    if not episodes:
        where = ", ".join(map(str, roots))
        reason = f" ({len(skipped)} broken runs skipped)" if skipped else ""
        raise NoRunsError(f"no runs (no readable episodes.csv) under {where}{reason}")
    return Runs(pd.concat(episodes, ignore_index=True), pd.DataFrame(runs), skipped, paths)
