"""Sweeps: job status files, ``sweep_index.csv`` and the Hydra callback that writes it.

Every job of a multirun writes ``job_status.json`` in its directory (``running``, then
``completed``, ``failed`` with the error, or ``dry_run``). A job whose status is
``completed`` is skipped when the sweep is run again, and a ``running`` one (killed) resumes
from its ``latest.pt`` (studies set ``resume: true``). At the end of a multirun the
:class:`SweepIndex` callback collects every job directory of the sweep into
``sweep_index.csv``: job directory, overrides, status, error and the key metrics of its
``summary.json``. ``python -m mapexplore.sweeps DIR`` rebuilds the index of a sweep that was
killed, and prints it.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import time
from pathlib import Path

import yaml
from hydra.experimental.callback import Callback

log = logging.getLogger(__name__)

STATUS_FILE = "job_status.json"
INDEX_FILE = "sweep_index.csv"
METRICS = (
    "algo",
    "floorplan",
    "frames",
    "train_episodes",
    "train_time_s",
    "eval_episodes",
    "eval_map_completeness",
    "eval_success_rate",
)
#: Failed jobs of the last multirun in this process (``python -m mapexplore`` exits 1 if any).
FAILED: list[str] = []


def read_status(job_dir: Path) -> dict:
    path = Path(job_dir) / STATUS_FILE
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


def write_status(job_dir: Path, status: str, **extra) -> None:
    """Write ``job_status.json`` atomically (a killed job leaves a whole file)."""
    job_dir = Path(job_dir)
    job_dir.mkdir(parents=True, exist_ok=True)
    data = {**read_status(job_dir), "status": status, "time": time.time(), **extra}
    tmp = job_dir / f".{STATUS_FILE}.tmp"
    tmp.write_text(json.dumps(data, indent=2))
    tmp.replace(job_dir / STATUS_FILE)


def job_dirs(sweep_dir: Path) -> list[Path]:
    """The job directories of a sweep: those holding ``.hydra/overrides.yaml``."""
    return sorted(p.parent.parent for p in Path(sweep_dir).glob("*/.hydra/overrides.yaml"))


def index_rows(sweep_dir: Path) -> list[dict]:
    rows = []
    for job in job_dirs(sweep_dir):
        overrides = yaml.safe_load((job / ".hydra" / "overrides.yaml").read_text()) or []
        status = read_status(job)
        row = {
            "job_dir": job.name,
            "overrides": " ".join(overrides),
            "status": status.get("status", "not_started"),
            "error": status.get("error", ""),
        }
        try:
            summary = json.loads((job / "summary.json").read_text())
        except (OSError, ValueError):
            summary = {}
        for key in METRICS:
            row[key] = _round(summary.get(key, ""))
        for plan, values in (summary.get("transfer") or {}).items():
            for key, value in values.items():
                row[f"transfer_{plan}_{key}"] = _round(value)
        rows.append(row)
    return rows


def _round(value):
    return round(value, 6) if isinstance(value, float) else value


def write_index(sweep_dir: Path) -> Path:
    """Collect the sweep's jobs into ``<sweep_dir>/sweep_index.csv``; return its path."""
    sweep_dir = Path(sweep_dir)
    rows = index_rows(sweep_dir)
    columns = ["job_dir", "overrides", "status", "error", *METRICS]
    for row in rows:
        columns += [k for k in row if k not in columns]
    path = sweep_dir / INDEX_FILE
    tmp = sweep_dir / f".{INDEX_FILE}.tmp"
    with open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns, restval="")
        writer.writeheader()
        writer.writerows(rows)
    tmp.replace(path)
    return path


def counts(rows: list[dict]) -> dict[str, int]:
    out: dict[str, int] = {}
    for row in rows:
        out[row["status"]] = out.get(row["status"], 0) + 1
    return out


class SweepIndex(Callback):
    """Hydra callback (``hydra.callbacks.sweep_index``): writes ``sweep_index.csv`` when a
    multirun ends and logs how many jobs completed, failed or were skipped."""

    def on_multirun_start(self, config, **kwargs) -> None:
        FAILED.clear()

    def on_multirun_end(self, config, **kwargs) -> None:
        sweep_dir = Path(config.hydra.sweep.dir)
        if not sweep_dir.is_dir():
            return
        path = write_index(sweep_dir)
        rows = index_rows(sweep_dir)
        FAILED[:] = [r["job_dir"] for r in rows if r["status"] == "failed"]
        summary = ", ".join(f"{n} {s}" for s, n in sorted(counts(rows).items()))
        log.info("sweep of %d jobs: %s; index %s", len(rows), summary, path)
        for row in rows:
            if row["status"] == "failed":
                log.error("failed: %s: %s", row["job_dir"], row["error"])


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m mapexplore.sweeps", description=__doc__)
    parser.add_argument("sweep_dir", type=Path)
    args = parser.parse_args(argv)
    if not job_dirs(args.sweep_dir):
        raise SystemExit(f"{args.sweep_dir}: no sweep jobs (no */.hydra/overrides.yaml)")
    path = write_index(args.sweep_dir)
    rows = index_rows(args.sweep_dir)
    for row in rows:
        print(f"{row['status']:<12} {row['job_dir']}")
    print(f"{len(rows)} jobs: {counts(rows)}; wrote {path}")


if __name__ == "__main__":
    main()
