from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import yaml

os.environ.setdefault("WANDB_MODE", "disabled")
if "PYTEST_XDIST_WORKER" in os.environ:  # one test process per core: one thread each (the
    import torch  # apps the tests start keep torch's default, as a user's run does)

    torch.set_num_threads(1)

from mapexplore.config import register_resolvers

register_resolvers()  # the config schema, for the tests that compose configs

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def maze():
    from mapexplore.floorplan import load_floorplan

    return load_floorplan("maze")


@pytest.fixture(scope="session")
def apartment():
    from mapexplore.floorplan import load_floorplan

    return load_floorplan("apartment")


def room_walls(w: float, h: float) -> list[list[float]]:
    """A closed w x h rectangle of walls with a corner at the origin."""
    return [[0, 0, w, 0], [w, 0, w, h], [w, h, 0, h], [0, h, 0, 0]]


def write_plan(path: Path, data: dict) -> Path:
    path.write_text(yaml.safe_dump(data))
    return path


def write_pgm(path: Path, img: np.ndarray) -> Path:
    """Write a binary (P5) PGM; row 0 is the top of the image."""
    with open(path, "wb") as f:
        f.write(f"P5\n{img.shape[1]} {img.shape[0]}\n255\n".encode())
        f.write(img.astype(np.uint8).tobytes())
    return path


def run_app(*args: str, timeout: float = 900, env: dict | None = None):
    """``python -m mapexplore ARGS`` in the repository; returns the CompletedProcess."""
    import subprocess
    import sys

    return subprocess.run(
        [sys.executable, "-m", "mapexplore", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )


@pytest.fixture(scope="session")
def smoke_sweep(tmp_path_factory):
    """The CI smoke sweep (``+experiment=smoke -m``), run once per test session."""
    out = tmp_path_factory.mktemp("sweeps") / "smoke"
    proc = run_app("+experiment=smoke", f"hydra.sweep.dir={out}", "-m")
    assert proc.returncode == 0, proc.stderr[-4000:]
    return out
