"""Does this machine repeat a recorded run? Train it again for its first training episodes
and compare them with the record, column by column.

    python -m mapexplore.repeat RECORD [--episodes 8] [--out CSV] -- OVERRIDES...

``RECORD`` is a run's ``episodes.csv`` (or its copy under ``analysis/results/<study>/episodes/``)
and ``OVERRIDES`` the Hydra overrides that made the run, say ``+experiment=ddpg_vs_drqn
budget=thesis method=drqn_baseline seed=0 threads=1``. The job trains in a scratch folder until
it has written ``--episodes`` training episodes, is stopped there, and its rows are compared
with the record's in every column but the wall time. The verdict is printed as one JSON line
and, with ``--out``, added to a CSV together with the host line
(:func:`mapexplore.host.describe`) and the environment variables that set the level of the
CPU kernels torch, MKL and oneDNN use (:data:`KERNEL_ENV`): set them on the command line, e.g.
``ATEN_CPU_CAPABILITY=avx2``, to ask whether a host of another CPU generation made the record.

A seed's run repeats exactly on one kind of CPU (``tests/test_train.py``), but float sums can
come out otherwise where the kernels use other vector instructions, and a learning run
drifts from the first such difference on.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mapexplore.errors import RepeatError
from mapexplore.host import commit, describe

#: environment variables that cap the vector instructions of torch's, MKL's and oneDNN's kernels
KERNEL_ENV = ("ATEN_CPU_CAPABILITY", "MKL_ENABLE_INSTRUCTIONS", "ONEDNN_MAX_CPU_ISA")
#: columns that differ between two runs of one seed on any machine
UNCOMPARED = ("wall_time_s",)


def train_rows(path: Path) -> list[dict[str, str]]:
    """The training episodes of an ``episodes.csv``, in episode order, as written."""
    with open(path, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r.get("phase") == "train"]
    return sorted(rows, key=lambda r: int(r["episode"]))


def first_difference(
    expected: list[dict[str, str]], got: list[dict[str, str]]
) -> tuple[int, str] | None:
    """The first (episode, column) where ``got`` differs from ``expected``; ``None`` if none.
    Columns the two do not share (a record from an older version) are not compared."""
    for want, have in zip(expected, got, strict=False):
        for column in want:
            if column in UNCOMPARED or column not in have:
                continue
            if want[column] != have[column]:
                return int(want["episode"]), column
    return None


def _train_until(overrides: list[str], folder: Path, episodes: int, timeout: float) -> Path:
    """Run the job in ``folder`` until it has written ``episodes`` training episodes."""
    cmd = [sys.executable, "-m", "mapexplore", *overrides, f"hydra.run.dir={folder}"]
    log = open(folder.parent / "job.log", "w")
    job = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    path, deadline = folder / "episodes.csv", time.monotonic() + timeout
    try:
        while job.poll() is None and time.monotonic() < deadline:
            if path.is_file() and len(train_rows(path)) >= episodes:
                break
            time.sleep(1.0)
    finally:
        if job.poll() is None:
            os.killpg(job.pid, signal.SIGTERM)
            try:
                job.wait(timeout=60)
            except subprocess.TimeoutExpired:
                os.killpg(job.pid, signal.SIGKILL)
                job.wait()
        log.close()
    if not path.is_file():
        tail = (folder.parent / "job.log").read_text()[-2000:]
        raise RepeatError(f"the job wrote no episodes (exit code {job.returncode}):\n{tail}")
    return path


def repeat(record: Path, overrides: list[str], episodes: int = 8, timeout: float = 3600.0) -> dict:
    """Train the recorded run again for its first ``episodes`` training episodes; the verdict."""
    if not record.is_file():
        raise RepeatError(f"no such record: {record}")
    expected = train_rows(record)[:episodes]
    if not expected:
        raise RepeatError(f"{record} holds no training episodes")
    if len(expected) < episodes:
        raise RepeatError(f"{record} holds {len(expected)} training episodes, not {episodes}")
    with tempfile.TemporaryDirectory(prefix="mapexplore-repeat-") as scratch:
        got = train_rows(_train_until(overrides, Path(scratch) / "run", episodes, timeout))
    got = got[:episodes]
    diff = first_difference(expected, got)
    if diff is None and len(got) < episodes:
        raise RepeatError(f"the job ended after {len(got)} of {episodes} training episodes")
    return {
        "commit": commit(),
        "record": str(record),
        "overrides": " ".join(overrides),
        "host": describe(),
        "kernel_env": " ".join(f"{k}={os.environ[k]}" for k in KERNEL_ENV if k in os.environ),
        "episodes": episodes,
        "repeats": diff is None,
        "first_different_episode": "" if diff is None else diff[0],
        "first_different_column": "" if diff is None else diff[1],
    }


def append(out: Path, row: dict) -> None:
    """Add ``row`` to the CSV ``out`` (its header written with the first row)."""
    new = not out.is_file()
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(row))
        if new:
            writer.writeheader()
        writer.writerow(row)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m mapexplore.repeat",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        usage="%(prog)s RECORD [--episodes N] [--out CSV] [--timeout S] -- OVERRIDES...",
    )
    parser.add_argument("record", type=Path, help="the recorded run's episodes.csv")
    parser.add_argument("--episodes", type=int, default=8, help="training episodes to compare")
    parser.add_argument("--out", type=Path, help="a CSV to add the verdict to")
    parser.add_argument("--timeout", type=float, default=3600.0, help="seconds for the job")
    argv = sys.argv[1:] if argv is None else list(argv)
    cut = argv.index("--") if "--" in argv else len(argv)
    args, overrides = parser.parse_args(argv[:cut]), argv[cut + 1 :]
    if args.episodes < 1:
        parser.error("--episodes must be at least 1")
    try:
        row = repeat(args.record, overrides, args.episodes, args.timeout)
    except RepeatError as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    if args.out:
        append(args.out, row)
    print(json.dumps(row))


if __name__ == "__main__":
    main()
