from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import room_walls

from mapexplore.floorplan.model import FloorPlan, Start
from mapexplore.sensors.lidar import Lidar, LidarParams
from mapexplore.sensors.odometry import Odometry, OdometryParams


def room(w=4.0, h=3.0, thickness=0.1, extra=()):
    walls = np.array([*room_walls(w, h), *extra], dtype=float)
    return FloorPlan("room", walls, (Start("a", 1.0, 1.0, 0.0),), thickness)


def brute_force(edges: np.ndarray, pose: np.ndarray, n: int) -> np.ndarray:
    """Every beam against every edge, no culling: the reference for the fast kernel."""
    ang = pose[2] + np.arange(n) * 2 * np.pi / n
    d = np.stack([np.cos(ang), np.sin(ang)], 1)[:, None, :]
    a = edges[None, :, :2] - pose[None, None, :2]
    e = edges[None, :, 2:] - edges[None, :, :2]
    cross = lambda u, v: u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]  # noqa: E731
    den = cross(d, e)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = cross(a, e) / den
        s = cross(a, d) / den
    ok = (den != 0) & (t > 0) & (s >= 0) & (s <= 1)
    return np.where(ok, t, np.inf).min(axis=1)


def test_exact_ranges_in_hand_built_room():
    plan = room()  # inner faces at x = 0.05, 3.95 and y = 0.05, 2.95
    lidar = Lidar(plan.wall_edges, LidarParams(num_beams=720))
    r = lidar.exact(np.array([[1.0, 1.0, 0.0]]))[0]
    assert r[0] == pytest.approx(2.95, abs=1e-6, rel=0)  # east
    assert r[180] == pytest.approx(1.95, abs=1e-6, rel=0)  # north
    assert r[360] == pytest.approx(0.95, abs=1e-6, rel=0)  # west
    assert r[540] == pytest.approx(0.95, abs=1e-6, rel=0)  # south
    assert r[90] == pytest.approx(1.95 / math.sin(math.pi / 4), abs=1e-6, rel=0)  # 45°, north wall
    # heading rotates the scan: facing north, beam 0 reads the north wall
    r2 = lidar.exact(np.array([[1.0, 1.0, math.pi / 2]]))[0]
    assert r2[0] == pytest.approx(1.95, abs=1e-6, rel=0)
    assert r2[180] == pytest.approx(0.95, abs=1e-6, rel=0)  # now west


def test_interior_obstacle_and_corner_beams():
    plan = room(extra=[[2.0, 0.0, 2.0, 2.0]])  # a partition, faces at x = 1.95 / 2.05
    lidar = Lidar(plan.wall_edges, LidarParams(num_beams=8))
    r = lidar.exact(np.array([[1.0, 1.0, 0.0]]))[0]
    assert r[0] == pytest.approx(0.95, abs=1e-6, rel=0)
    # 45° (ray y = x) meets the partition's face at (1.95, 1.95), below its capped top
    assert r[1] == pytest.approx(math.hypot(0.95, 0.95), abs=1e-6, rel=0)


def test_matches_brute_force_everywhere(apartment):
    lidar = Lidar(apartment.wall_edges, LidarParams(num_beams=720, max_range=100.0))
    rng = np.random.default_rng(0)
    free = np.argwhere(apartment.free_mask & (apartment.clearance > 0.15))
    xs, ys = apartment.grid.cell_centres()
    for _ in range(25):
        r, c = free[rng.integers(len(free))]
        pose = np.array([xs[c] + rng.uniform(-0.02, 0.02), ys[r], rng.uniform(-np.pi, np.pi)])
        fast = lidar.exact(pose[None])[0]
        ref = np.clip(brute_force(apartment.wall_edges, pose, 720), 0.2, 100.0)
        np.testing.assert_allclose(fast, ref, atol=1e-6, rtol=0)  # float32 output


def test_range_limits():
    big = room(40.0, 40.0)
    lidar = Lidar(big.wall_edges, LidarParams())
    r = lidar.exact(np.array([[20.0, 20.0, 0.0]]))[0]
    assert np.all(r == 10.0)  # nothing within max range
    near = Lidar(room().wall_edges, LidarParams())
    r = near.exact(np.array([[0.2, 1.5, 0.0]]))[0]  # 0.15 m from the west face
    assert r[360] == 0.2  # clipped to the minimum


def test_noise_statistics_and_zero_noise():
    plan = room()
    pose = np.array([[1.0, 1.0, 0.3]])
    exact = Lidar(plan.wall_edges, LidarParams()).exact(pose)
    noisy = Lidar(plan.wall_edges, LidarParams(noise_std=0.01))
    rng = np.random.default_rng(1)
    err = np.concatenate([noisy.scan(pose, rng)[0] - exact[0] for _ in range(50)])
    assert abs(err.mean()) < 1e-3
    assert err.std() == pytest.approx(0.01, rel=0.05)
    clean = Lidar(plan.wall_edges, LidarParams(noise_std=0.0))
    np.testing.assert_array_equal(clean.scan(pose, rng), exact)


def test_bad_lidar_params():
    with pytest.raises(ValueError, match="min_range < max_range"):
        LidarParams(min_range=5.0, max_range=1.0)
    with pytest.raises(ValueError, match="noise_std"):
        LidarParams(noise_std=-1.0)


# ----------------------------------------------------------------------------- odometry
def _drive(params: OdometryParams, seed: int, steps: int = 300) -> float:
    odo = Odometry(1, params)
    true = np.array([[0.0, 0.0, 0.0]])
    odo.reset(np.array([0]), true)
    rng = np.random.default_rng(seed)
    for k in range(steps):
        yaw = true[0, 2] + (0.15 if (k // 40) % 2 else -0.1)
        true = np.array(
            [
                [
                    true[0, 0] + 0.04 * math.cos(yaw),
                    true[0, 1] + 0.04 * math.sin(yaw),
                    (yaw + math.pi) % (2 * math.pi) - math.pi,
                ]
            ]
        )
        est = odo.update(true, rng)
    return float(np.hypot(*(est[0, :2] - true[0, :2])))


def test_odometry_exact_without_noise():
    assert _drive(OdometryParams(0, 0, 0, 0), seed=0) < 1e-9


def test_odometry_reverse_motion_exact():
    odo = Odometry(1, OdometryParams(0, 0, 0, 0))
    odo.reset(np.array([0]), np.array([[1.0, 1.0, 0.5]]))
    back = np.array([[1.0 - 0.1 * math.cos(0.5), 1.0 - 0.1 * math.sin(0.5), 0.5]])
    np.testing.assert_allclose(odo.update(back, np.random.default_rng(0)), back, atol=1e-12)


def test_odometry_drift_grows_with_noise():
    def mean_drift(scale):
        p = OdometryParams(0.02 * scale, 0.02 * scale, 0.02 * scale, 0.005 * scale)
        return np.mean([_drive(p, seed) for seed in range(20)])

    low, high = mean_drift(1.0), mean_drift(4.0)
    assert 0 < low < high
    assert high > 2.5 * low
