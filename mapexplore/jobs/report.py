"""The few lines a job ends with: what the tests gave and where the files are."""

from __future__ import annotations

import csv
import logging
from pathlib import Path

log = logging.getLogger("mapexplore")

#: Files worth naming at the end of a run, when they exist.
NAMED_FILES = ("episodes.csv", "summary.json", "latest.pt", "best.pt", "best_eval_map.png",
               "best_eval_route.png", "best_eval.gif", "eval_summary.csv", "map.png",
               "episode.gif")  # fmt: skip


def _periodic(run_dir: Path) -> str:
    try:
        with open(run_dir / "episodes.csv", newline="") as f:
            rows = [r for r in csv.DictReader(f) if r.get("eval_set") == "periodic"]
    except OSError:
        return ""
    by_frame: dict[int, list[float]] = {}
    for r in rows:
        by_frame.setdefault(int(r["env_steps"]), []).append(float(r["map_completeness"]))
    return ", ".join(f"{k}: {sum(v) / len(v):.3f}" for k, v in sorted(by_frame.items()))


def final_report(summary: dict, run_dir: Path) -> None:
    """Log a short end-of-run summary of ``summary`` (a job's ``summary.json``)."""
    comp, rate = summary.get("eval_map_completeness"), summary.get("eval_success_rate")
    n = int(summary.get("eval_episodes") or 0)
    head = f"{summary.get('algo')} on {summary.get('floorplan')}"
    if summary.get("frames"):
        head += f": {summary['frames']} frames, {summary.get('train_time_s', 0):.0f} s training"
    lines = [head]
    if comp is not None:
        at_c = round((rate or 0.0) * n)
        lines.append(f"final test: completeness {comp:.3f}, {at_c} of {n} episodes at C")
    if periodic := _periodic(run_dir):
        lines.append(f"periodic tests (frame: completeness): {periodic}")
    for plan, values in (summary.get("transfer") or {}).items():
        lines.append(
            f"on {plan}: completeness {values['map_completeness']:.3f}, success "
            f"{values['success_rate']:.0%} of {values['episodes']}"
        )
    files = [f for f in NAMED_FILES if (run_dir / f).exists()]
    lines.append(f"files in {run_dir}: {', '.join(files)}")
    log.info("\n  ".join(lines))
