"""The machine a run's numbers came from, in one line.

The same seed gives the same run only where torch computes the same float sums, and two CPUs
sold under one name can differ in the vector instructions torch's kernels use (AVX2 on one
generation, AVX512 on the next), so the line names the CPU's family and model numbers and the
kernel level torch picked, as well as the CPU's name. ``python -m mapexplore.host`` prints it;
``analysis/reproduce.sh`` records it with each invocation and the benchmark with its figures.
``python -m mapexplore.host --commit`` prints the checkout's commit as the results scripts
record it (:func:`commit`).
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
from pathlib import Path

CPUINFO = Path("/proc/cpuinfo")
NUMBERS = (("cpu family", "family"), ("model", "model"))  # x86 /proc/cpuinfo keys
DIRTY = " (with uncommitted changes)"


def cpu_fields(text: str) -> dict[str, str]:
    """The first processor's ``key: value`` lines of a ``/proc/cpuinfo`` text."""
    fields: dict[str, str] = {}
    for line in text.splitlines():
        if not line.strip():
            if fields:  # the blank line after the first processor's block
                break
            continue
        key, sep, value = line.partition(":")
        if sep:
            fields.setdefault(key.strip(), value.strip())
    return fields


def describe(cpuinfo: Path = CPUINFO) -> str:
    """``"AMD EPYC (family 26, model 2, torch kernels AVX512), 2 cores, torch 2.13.0+cpu"``:
    the CPU's name, its family and model numbers where ``/proc/cpuinfo`` has them, torch's
    CPU kernel level, the core count and torch's version."""
    import torch

    fields = cpu_fields(cpuinfo.read_text()) if cpuinfo.is_file() else {}
    name = fields.get("model name") or platform.processor() or platform.machine()
    kind = [f"{label} {fields[key]}" for key, label in NUMBERS if key in fields]
    kind.append(f"torch kernels {torch.backends.cpu.get_cpu_capability()}")
    return f"{name} ({', '.join(kind)}), {os.cpu_count()} cores, torch {torch.__version__}"


def commit(cwd: Path | None = None) -> str:
    """The checkout's commit, with :data:`DIRTY` after it when its files differ from it;
    empty outside a git checkout. Changes under ``analysis/results`` do not count: they are
    what the command recording the commit has just written."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True, text=True, check=True
        ).stdout.strip()
        diff = subprocess.run(
            ["git", "diff", "--quiet", "HEAD", "--", ".", ":!analysis/results"],
            cwd=cwd,
            capture_output=True,
        )
    except (OSError, subprocess.CalledProcessError):
        return ""
    return head + (DIRTY if diff.returncode else "")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m mapexplore.host", description=__doc__)
    parser.add_argument("--commit", action="store_true", help="print the checkout's commit")
    args = parser.parse_args(argv)
    print(commit() if args.commit else describe())


if __name__ == "__main__":
    main()
