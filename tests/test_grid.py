from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from conftest import room_walls

from mapexplore.floorplan.model import FloorPlan, GridSpec, Start
from mapexplore.sensors.lidar import Lidar, LidarParams
from mapexplore.slam.grid import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    GridParams,
    OccupancyGrids,
    map_completeness,
    map_entropy,
    probabilities,
    save_ros_map,
)
from mapexplore.slam.mappers import GroundTruthMapper


def test_entropy_on_hand_made_grid():
    p = np.array([[0.5, 0.5], [0.0, 1.0]])
    assert map_entropy(p) == pytest.approx(2 * math.log(2))
    q = np.array([[0.2]])
    assert map_entropy(q) == pytest.approx(-(0.2 * math.log(0.2) + 0.8 * math.log(0.8)))


def test_probabilities_follow_eq_2_23():
    t = np.array([[UNKNOWN, FREE, OCCUPIED]], dtype=np.int8)
    np.testing.assert_array_equal(probabilities(t), [[0.5, 0.0, 1.0]])


def test_completeness_on_hand_made_grid():
    t = np.full((3, 3), UNKNOWN, dtype=np.int8)
    t[0, :] = FREE
    t[1, 0] = OCCUPIED  # known, but outside the free mask
    mask = np.zeros((3, 3), bool)
    mask[0, :2] = mask[2, :] = True  # 5 free cells, 2 of them known
    assert map_completeness(t, mask) == pytest.approx(2 / 5)


def _corridor():
    """A 2 x 0.5 m corridor and its grid; the robot sits at (0.5, 0.25)."""
    plan = FloorPlan("corridor", np.array(room_walls(2.0, 0.5), float), (Start("a", 0.5, 0.25, 0),))
    lidar = Lidar(plan.wall_edges, LidarParams(num_beams=720))
    grids = OccupancyGrids(plan.grid, 1, plan.free_mask, GridParams())
    return plan, lidar, grids


def _scan(lidar, grids, pose, max_range=10.0):
    p = np.asarray(pose, float)
    ranges = np.minimum(lidar.exact(p[None])[0], max_range)
    grids.integrate(np.array([0]), p[None], ranges[None], lidar.params.angles, max_range)
    return ranges


def test_inverse_sensor_model_in_a_corridor():
    plan, lidar, grids = _corridor()
    _scan(lidar, grids, [0.5, 0.25, 0.0])
    t = grids.ternary(0)
    xs, ys = plan.grid.cell_centres()
    row = int(np.argmin(np.abs(ys - 0.25)))
    inside = (xs > 0.05) & (xs < 1.95)
    assert np.all(t[row, inside] == FREE)  # everything between the end walls is free
    east = int(np.argmin(np.abs(xs - 2.0)))
    assert OCCUPIED in t[row, east - 1 : east + 1]  # the end wall is an obstacle
    assert np.all(t[row, xs > 2.1] == UNKNOWN)  # nothing is known behind it
    assert np.all(t[ys > 0.6] == UNKNOWN) and np.all(t[ys < -0.1] == UNKNOWN)
    lo = grids.logodds[0, row]
    assert lo[inside].max() == pytest.approx(-0.4)  # one update per cell per scan
    assert lo.max() == pytest.approx(0.85)


def test_max_range_beams_mark_no_obstacle():
    plan, lidar, grids = _corridor()
    _scan(lidar, grids, [0.5, 0.25, 0.0], max_range=1.0)  # the east wall is out of range
    t = grids.ternary(0)
    xs, ys = plan.grid.cell_centres()
    row = int(np.argmin(np.abs(ys - 0.25)))
    assert np.all(t[row, (xs > 1.3) & (xs < 1.45)] == FREE)
    assert np.all(t[row, xs > 1.55] == UNKNOWN)
    assert not np.any(t[:, xs > 1.55] == OCCUPIED)


def test_log_odds_are_clamped():
    _, lidar, grids = _corridor()
    for _ in range(50):
        _scan(lidar, grids, [0.5, 0.25, 0.0])
    assert grids.logodds.min() == pytest.approx(-6.0)
    assert grids.logodds.max() == pytest.approx(6.0)


def test_counts_match_published_map_in_a_room():
    plan = FloorPlan("room", np.array(room_walls(4, 3), float), (Start("a", 1, 1, 0),))
    lidar = Lidar(plan.wall_edges, LidarParams())
    mapper = GroundTruthMapper(plan, 1, LidarParams())
    pose = np.array([[1.0, 1.0, 0.0]])
    mapper.reset(np.array([0]), lidar.exact(pose), pose, pose)
    t = mapper.ternary(0)
    assert mapper.completeness()[0] == pytest.approx(map_completeness(t, plan.free_mask))
    assert mapper.entropy()[0] == pytest.approx(map_entropy(probabilities(t)))
    # a convex room is seen whole from one pose
    assert mapper.completeness()[0] > 0.99
    # the walls are mapped as occupied where beams hit them
    xs, _ys = plan.grid.cell_centres()
    col = int(np.argmin(np.abs(xs - 4.0)))  # the wall's column; its face is a cell boundary
    east = (t[:, col - 1 : col + 1] == OCCUPIED).any(axis=1)
    assert east.sum() > 50  # of the 59 rows along the inner face


def test_clear_resets_one_grid_only():
    plan, lidar, _ = _corridor()
    g = OccupancyGrids(plan.grid, 2, plan.free_mask)
    pose = np.array([0.5, 0.25, 0.0])
    for i in range(2):
        g.integrate(np.array([i]), pose[None], lidar.exact(pose[None]), lidar.params.angles, 10.0)
    g.clear(np.array([0]))
    assert g.completeness()[0] == 0 and g.completeness()[1] > 0
    assert np.all(g.ternary(0) == UNKNOWN)


def test_save_ros_map_round_trip(tmp_path):
    t = np.full((4, 6), UNKNOWN, dtype=np.int8)
    t[0, :] = FREE
    t[3, 5] = OCCUPIED
    spec = GridSpec(-1.0, 2.0, 6, 4, 0.05)
    pgm, yml = save_ros_map(t, spec, tmp_path / "m")
    meta = yaml.safe_load(yml.read_text())
    assert meta["image"] == "m.pgm" and meta["resolution"] == 0.05
    assert meta["origin"] == [-1.0, 2.0, 0.0]
    from PIL import Image

    img = np.asarray(Image.open(pgm))
    assert img.shape == (4, 6)
    assert np.all(img[-1] == 254)  # row 0 (lowest y) is the image's bottom row
    assert img[0, 5] == 0 and img[1, 1] == 205


def test_scan_ids_wrap_without_losing_known_cells():
    from mapexplore.slam.grid import STAMP_WRAP

    _, lidar, grids = _corridor()
    _scan(lidar, grids, [0.5, 0.25, 0.0])
    known, completeness = grids.counts.copy(), grids.completeness().copy()
    grids._scan_id[0] = STAMP_WRAP
    _scan(lidar, grids, [0.5, 0.25, 0.0])
    assert grids._scan_id[0] == 2
    np.testing.assert_array_equal(grids.counts, known)  # nothing is counted twice
    assert grids.completeness() == pytest.approx(completeness)
    assert (grids.stamp[0] > 0).sum() == known[0, 0]
    assert OCCUPIED in grids.ternary(0)  # this scan's hits still took precedence
