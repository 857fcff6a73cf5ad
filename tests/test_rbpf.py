"""The particle-filter SLAM: resampling, scan matching, accuracy, and training with it."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import run_app

from mapexplore.floorplan import load_floorplan
from mapexplore.sensors.lidar import LidarParams
from mapexplore.slam.grid import OccupancyGrids
from mapexplore.slam.rbpf import (
    RBPFMapper,
    RBPFParams,
    match_particles,
    n_eff,
    needs_resampling,
    systematic_resample,
)


def test_resampling_triggers_exactly_at_the_threshold():
    at = np.array([0.5, 0.5, 0.0, 0.0])  # N_eff = 2 = N / 2: not below
    assert n_eff(at) == pytest.approx(2.0)
    assert not needs_resampling(at, 0.5)
    below = np.array([0.5 + 1e-6, 0.5 - 1e-6, 0.0, 0.0])
    assert n_eff(below) < 2.0 and needs_resampling(below, 0.5)
    uniform = np.full(80, 1 / 80)
    assert n_eff(uniform) == pytest.approx(80) and not needs_resampling(uniform, 0.5)


def test_systematic_resampling_draws_in_proportion():
    rng = np.random.default_rng(0)
    idx = systematic_resample(np.array([0.5, 0.25, 0.25, 0.0]), rng)
    assert sorted(idx.tolist()) == [0, 0, 1, 2]  # exact counts: low variance
    counts = np.bincount(systematic_resample(np.array([0.7, 0.2, 0.1]), rng), minlength=3)
    assert counts.sum() == 3 and counts[0] >= 2


def test_copy_on_resample_copies_only_moved_rows():
    plan = load_floorplan("maze")
    grids = OccupancyGrids(plan.grid, 3, plan.free_mask)
    grids.logodds[0] = 1.0
    grids.logodds[1] = 2.0
    grids.logodds[2] = 3.0
    grids.counts[:] = [[10, 5], [20, 6], [30, 7]]
    grids.copy_rows(np.array([1, 1, 0]), np.array([0, 1, 2]))  # 0 <- 1, 2 <- 0 (old 0)
    assert (grids.logodds[0] == 2.0).all() and (grids.logodds[1] == 2.0).all()
    assert (grids.logodds[2] == 1.0).all()  # the source was read before row 0 changed
    assert grids.counts.tolist() == [[20, 6], [20, 6], [10, 5]]


def test_scan_matching_recovers_a_known_offset():
    from mapexplore.sensors.lidar import Lidar

    plan = load_floorplan("apartment")
    lidar_params = LidarParams()
    lidar = Lidar(plan.wall_edges, lidar_params)
    true = np.array([[3.0, 2.5, 0.3]])
    scan = lidar.scan(true, np.random.default_rng(0))
    grids = OccupancyGrids(plan.grid, 1, plan.free_mask)
    for _ in range(3):  # a confident map from the true pose
        grids.integrate(np.arange(1), true, scan, lidar_params.angles, lidar_params.max_range)
    sub = np.arange(0, 720, 18)
    for offset in ([0.04, -0.03, 0.03], [0.08, 0.06, -0.05]):
        start = true + np.array([offset])
        poses = start.copy()
        ll = np.empty(1)
        match_particles(
            grids.logodds,
            grids.stamp,
            np.arange(1),
            poses,
            np.ascontiguousarray(scan[0, sub], dtype=np.float64),
            np.cos(lidar_params.angles[sub]),
            np.sin(lidar_params.angles[sub]),
            lidar_params.max_range,
            plan.grid.origin_x,
            plan.grid.origin_y,
            plan.grid.resolution,
            grids.params.occupied_logodds,
            1,
            0.05,
            0.05,
            0.05,
            3,
            ll,
        )
        before = np.hypot(*(start[0, :2] - true[0, :2]))
        after = np.hypot(*(poses[0, :2] - true[0, :2]))
        assert after <= 0.025 < before  # within half a 0.05 m cell, from 5 or 10 cm off
        assert abs(poses[0, 2] - true[0, 2]) < 0.01 < abs(offset[2])


@pytest.mark.slow
def test_rbpf_accuracy_on_a_two_minute_apartment_drive(tmp_path):
    from mapexplore.slam.compare import compare, write

    result = compare("apartment", steps=600, seed=0)
    m = result["metrics"]
    assert m["drive_m"] > 15  # the scripted explorer really drives
    assert m["ate_rmse_m_rbpf"] <= 0.05
    assert m["ate_rmse_m_rbpf"] <= m["ate_rmse_m_odometry"] / 3
    assert m["rbpf_map_agreement"] >= 0.95
    assert m["rbpf_scans"] > 300 and m["particles"] == 80
    write(result, tmp_path)
    assert json.loads((tmp_path / "slam_compare.json").read_text())["plan"] == "apartment"
    assert (tmp_path / "maps.png").stat().st_size > 1000
    assert (tmp_path / "pose_error.png").stat().st_size > 1000


def test_mapper_seam_and_diagnostics():
    plan = load_floorplan("maze")
    m = RBPFMapper(plan, 2, LidarParams(), params=RBPFParams(particles=5, seed=1))
    from mapexplore.slam.compare import drive

    scans, odoms, trues, _ = drive(plan, 30, seed=0)
    both = lambda a, t: np.repeat(a[t : t + 1], 2, 0)  # noqa: E731
    m.reset(np.arange(2), both(scans, 0), both(odoms, 0), both(trues, 0))
    for t in range(1, 31):
        m.update(both(scans, t), both(odoms, t), both(trues, t))
    d = m.diagnostics()
    assert (d["scans"] > 1).all() and (d["n_eff"] <= 5).all()
    assert m.pose.shape == (2, 3) and np.hypot(*(m.pose[0, :2] - trues[30, :2])) < 0.1
    assert m.completeness().shape == (2,) and 0 < m.completeness()[0] <= 1
    assert m.ternary(1).shape == plan.grid.shape
    assert m.memory_bytes() == 2 * 5 * plan.grid.width * plan.grid.height * 6


@pytest.mark.parametrize(
    "reward",
    [pytest.param(r, marks=pytest.mark.slow) for r in ("baseline", "oracle", "infogain")]
    + ["curiosity"],
)  # one reward by default, every reward with the slow tests
def test_training_smoke_with_rbpf(tmp_path, reward):
    out = tmp_path / "run"
    proc = run_app(
        "mode=train",
        "budget=smoke",
        "slam=rbpf",
        "slam.particles=20",
        f"reward={reward}",
        "train.num_envs=2",
        f"hydra.run.dir={out}",
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    import csv

    with open(out / "episodes.csv") as f:
        rows = list(csv.DictReader(f))
    assert rows and all(float(r["pose_error_m"]) < 0.3 for r in rows)
    assert any(float(r["pose_error_m"]) > 0 for r in rows)  # estimated, not the true pose
    assert all(1.0 <= float(r["n_eff_min"]) <= 20.0 for r in rows)
