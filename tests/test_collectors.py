"""Collection past one process: TorchRL's MultiSyncCollector here, its RayCollector on Ray."""

from __future__ import annotations

import csv
import json

import pytest
from conftest import run_app

SMOKE = ("budget=smoke", "budget.frames=480", "budget.max_steps=100", "threads=1")


def _train_rows(out) -> list[dict]:
    with open(out / "episodes.csv") as f:
        return [r for r in csv.DictReader(f) if r["phase"] == "train"]


def test_two_worker_processes_collect_a_whole_run(tmp_path):
    """Two processes of two robots each: the run collects its budget, every robot's finished
    episodes are rows (T = 100 steps: 480 frames are 4 x 120 steps, one episode each), and
    the tests run as in one process."""
    out = tmp_path / "run"
    proc = run_app(*SMOKE, "train.collector=multi", "train.workers=2", "train.num_envs=2",
                   "budget.frames_per_batch=40", f"hydra.run.dir={out}")  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == 480 and summary["eval_episodes"] == 2
    rows = _train_rows(out)
    assert len(rows) == 4 and {int(r["actions"]) for r in rows} == {100}


def test_a_batch_that_does_not_split_over_the_workers_is_one_line(tmp_path):
    proc = run_app(*SMOKE, "train.collector=multi", "train.workers=3", "train.num_envs=4",
                   f"hydra.run.dir={tmp_path / 'run'}")  # fmt: skip
    text = proc.stderr + proc.stdout
    assert proc.returncode == 2 and "Traceback" not in text, text[-2000:]
    assert "budget.frames_per_batch=40 must be a multiple of" in text


@pytest.mark.slow
def test_ray_actors_collect_a_whole_run(tmp_path):
    """TorchRL's RayCollector with two collector actors on a local Ray (``mapexplore[ray]``)."""
    pytest.importorskip("ray")
    out = tmp_path / "run"
    proc = run_app(*SMOKE, "train.collector=ray", "train.workers=2", "train.num_envs=2",
                   "budget.frames_per_batch=40", "train.ray_init={num_cpus:2}",
                   f"hydra.run.dir={out}")  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert json.loads((out / "summary.json").read_text())["frames"] == 480
    assert len(_train_rows(out)) == 4


def test_ray_actors_get_ten_minutes_to_join_the_weight_sync(monkeypatch):
    """TorchRL's Ray weight sync waits a module-wide 60 s for the actors; the run raises it
    (the name is TorchRL's own: if it goes, this fails rather than the patch doing nothing)."""
    from datetime import timedelta

    import torchrl.weight_update._ray as ray_sync

    from mapexplore.run.training import _patient_ray_weight_sync

    monkeypatch.setattr(ray_sync, "_DIST_TIMEOUT", timedelta(seconds=60))
    _patient_ray_weight_sync()
    assert ray_sync._DIST_TIMEOUT == timedelta(seconds=600)
