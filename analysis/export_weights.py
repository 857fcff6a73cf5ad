"""A run's trained weights as a small checkpoint for ``mode=eval`` (no env snapshot, no
replay): ``python analysis/export_weights.py RUN/latest.pt analysis/weights/NAME.pt``."""

from __future__ import annotations

import sys
from pathlib import Path

import torch

#: What ``mode=eval`` reads from a checkpoint.
KEPT = ("format", "algo", "obs_dim", "frames", "agent", "config", "identity")


def export(src: Path, dst: Path) -> None:
    state = torch.load(src, weights_only=False, map_location="cpu")
    dst.parent.mkdir(parents=True, exist_ok=True)
    torch.save({k: state[k] for k in KEPT if k in state}, dst)
    print(f"{dst}: {dst.stat().st_size / 1e6:.2f} MB, {state['algo']}, {state['frames']} frames")


if __name__ == "__main__":
    export(Path(sys.argv[1]), Path(sys.argv[2]))
