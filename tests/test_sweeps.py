"""Studies as Hydra multirun sweeps: grids, the smoke sweep, failures, reruns, launchers."""

from __future__ import annotations

import csv
import importlib.util
import json
import signal
import subprocess
import sys
import time

import pytest
import yaml
from conftest import ROOT, run_app

GRIDS = {
    "reward_comparison": 30,  # (4 rewards + frontier) x 2 plans x 3 seeds
    "generalization": 15,  # (4 rewards + frontier) x 3 seeds
    "random_start": 6,  # fixed / uniform start x 3 seeds
    "ddpg_vs_drqn": 18,  # 2 algorithms x 3 rewards x 3 seeds
    "k_tuning": 36,  # 4 k x 3 alpha x 3 seeds
    "smoke": 8,  # 4 arms x 2 start modes
}


def _index(sweep_dir):
    with open(sweep_dir / "sweep_index.csv") as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize("study", sorted(GRIDS))
def test_dry_run_lists_each_study_grid(tmp_path, study):
    proc = run_app(f"+experiment={study}", "dry_run=true", f"hydra.sweep.dir={tmp_path}", "-m")
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = _index(tmp_path)
    assert len(rows) == GRIDS[study]
    assert {r["status"] for r in rows} == {"dry_run"}
    assert len({r["overrides"] for r in rows}) == GRIDS[study]  # every job distinct
    assert not any((tmp_path / r["job_dir"] / "episodes.csv").exists() for r in rows)


def test_dry_run_of_one_job_prints_its_config_and_trains_nothing(tmp_path):
    run_dir = tmp_path / "run"
    args = ("+experiment=ddpg_vs_drqn", "method=drqn_baseline", "+reward.terms.idle.weight=0.1")
    proc = run_app(*args, "dry_run=true", f"hydra.run.dir={run_dir}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    logged = [line for line in proc.stdout.splitlines() if line.startswith("[")]  # Hydra's log
    cfg = yaml.safe_load("\n".join(line for line in proc.stdout.splitlines() if line not in logged))
    assert cfg["algo"]["name"] == "drqn"
    assert cfg["reward"]["terms"]["idle"] == {"weight": 0.1}  # the added term
    assert cfg["reward"]["terms"]["map_completed"]["threshold"] == 0.93  # resolved
    assert any("nothing was run" in line for line in logged)
    assert not (run_dir / "episodes.csv").exists()
    bad = run_app("dry_run=true", "episode.max_steps=${nowhere}", f"hydra.run.dir={run_dir}")
    assert bad.returncode == 2
    assert "does not resolve" in bad.stdout + bad.stderr
    assert "Traceback" not in bad.stdout + bad.stderr


def test_study_sweep_dir_is_stable_and_jobs_are_named_by_overrides():
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=["+experiment=generalization", "budget=smoke"])
    assert cfg.study == "generalization" and cfg.mode == "train" and cfg.resume
    assert list(cfg.eval.plans) == ["apartment", "apartment2"] and cfg.eval.starts == "all"
    assert cfg.algo.name == "ddpg" and "curiosity" in cfg.reward.terms


def test_smoke_sweep_runs_every_kind_of_job(smoke_sweep):
    rows = _index(smoke_sweep)
    assert len(rows) == GRIDS["smoke"] and {r["status"] for r in rows} == {"completed"}
    by_algo = {r["algo"] for r in rows}
    assert by_algo == {"ddpg", "drqn", "frontier"}
    for r in rows:
        job = smoke_sweep / r["job_dir"]
        with open(job / "episodes.csv") as f:
            eps = list(csv.DictReader(f))
        plans = {e["floorplan"] for e in eps if e["phase"] == "eval"}
        assert plans == {"maze", "apartment2"}, r["job_dir"]  # final eval + transfer
        assert r["transfer_apartment2_episodes"] == "2"
        assert 0.0 <= float(r["eval_map_completeness"]) <= 1.0
        if r["algo"] != "frontier":
            assert int(r["frames"]) >= 400 and any(e["phase"] == "train" for e in eps)
        config = (job / ".hydra" / "config.yaml").read_text()
        assert "study: smoke" in config


def test_rerun_of_a_finished_sweep_skips_every_job(smoke_sweep):
    before = {p: p.stat().st_mtime for p in smoke_sweep.glob("*/episodes.csv")}
    proc = run_app("+experiment=smoke", f"hydra.sweep.dir={smoke_sweep}", "-m")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "already completed; skipped" in proc.stderr + proc.stdout
    assert {p: p.stat().st_mtime for p in smoke_sweep.glob("*/episodes.csv")} == before


def test_a_failing_job_does_not_stop_the_others(tmp_path):
    proc = run_app(
        "mode=eval",
        "algo=frontier",
        "budget=smoke",
        f"env.floorplan=maze,{tmp_path / 'missing.yaml'}",
        f"hydra.sweep.dir={tmp_path / 'sweep'}",
        "-m",
    )
    assert proc.returncode == 1  # the sweep reports its failure...
    rows = _index(tmp_path / "sweep")
    status = {r["overrides"].split("env.floorplan=")[1]: r for r in rows}
    assert status["maze"]["status"] == "completed"  # ...after running every job
    failed = status[str(tmp_path / "missing.yaml")]
    assert failed["status"] == "failed" and "missing.yaml" in failed["error"]


def test_killed_sweep_rerun_finishes_only_what_was_missing(tmp_path):
    sweep = tmp_path / "sweep"
    args = [
        sys.executable,
        "-m",
        "mapexplore",
        "mode=train",
        "budget=smoke",
        "resume=true",
        "seed=0,1,2",
        f"hydra.sweep.dir={sweep}",
        "-m",
    ]
    proc = subprocess.Popen(args, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    first, second = sweep / "0" / "job_status.json", sweep / "1" / "job_status.json"
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None:
        if first.exists() and json.loads(first.read_text())["status"] == "completed":
            if second.exists():
                break
        time.sleep(0.1)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert json.loads(first.read_text())["status"] == "completed"
    assert json.loads(second.read_text())["status"] == "running"  # killed mid-job
    done_at = json.loads(first.read_text())["time"]
    rerun = run_app(*args[3:])
    assert rerun.returncode == 0, rerun.stderr[-3000:]
    rows = _index(sweep)
    assert [r["status"] for r in rows] == ["completed"] * 3
    assert json.loads(first.read_text())["time"] == done_at  # not run again
    for job in ("0", "1", "2"):
        with open(sweep / job / "episodes.csv") as f:
            eps = [e for e in csv.DictReader(f) if e["phase"] == "train"]
        assert [int(e["episode"]) for e in eps] == list(range(len(eps)))  # no gap, no repeat


@pytest.mark.parametrize(
    "launcher", ["joblib", pytest.param("submitit_local", marks=pytest.mark.slow)]
)
def test_parallel_launchers_run_a_sweep(tmp_path, launcher):
    proc = run_app(
        "+experiment=smoke",
        f"hydra/launcher={launcher}",
        "method=frontier",
        "env.start=first,uniform",
        f"hydra.sweep.dir={tmp_path}",
        "-m",
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = _index(tmp_path)
    assert len(rows) == 2 and {r["status"] for r in rows} == {"completed"}


@pytest.mark.slow
@pytest.mark.skipif(
    importlib.util.find_spec("hydra_plugins.hydra_ray_launcher") is None,
    reason='needs the ray extra: pip install -e ".[ray]"',
)
def test_ray_launcher_runs_the_smoke_sweep_on_a_local_ray(tmp_path):
    proc = run_app(
        "+experiment=smoke",
        "hydra/launcher=ray",
        "+hydra.launcher.ray.init.num_cpus=2",
        "method=frontier,ddpg_baseline",
        "env.start=first",
        f"hydra.sweep.dir={tmp_path}",
        "-m",
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = _index(tmp_path)
    assert len(rows) == 2 and {r["status"] for r in rows} == {"completed"}
