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


def _single_beam_grid():
    spec = GridSpec(0.0, 0.0, 40, 5, 0.05)
    return OccupancyGrids(spec, 1, np.ones(spec.shape, bool), GridParams())


def test_inverse_sensor_model_single_beam():
    g = _single_beam_grid()
    pose = np.array([0.025, 0.125, 0.0])  # centre of cell (2, 0), beam along +x
    g.integrate(0, pose, np.array([1.0]), np.array([0.0]), 10.0)
    t = g.ternary(0)
    row = t[2]
    assert np.all(row[:20] == FREE)  # cells 0..19 lie before x = 1.025
    assert row[20] == OCCUPIED  # the hit at x = 1.025 is in cell 20
    assert np.all(row[21:] == UNKNOWN)
    assert np.all(t[[0, 1, 3, 4]] == UNKNOWN)
    lo = g.logodds[0, 2]
    assert lo[0] == pytest.approx(-0.4) and lo[20] == pytest.approx(0.85)


def test_max_range_beam_marks_no_obstacle():
    g = _single_beam_grid()
    g.integrate(0, np.array([0.025, 0.125, 0.0]), np.array([1.0]), np.array([0.0]), 1.0)
    assert not np.any(g.ternary(0) == OCCUPIED)
    assert np.all(g.ternary(0)[2, :21] == FREE)


def test_each_cell_updated_once_per_scan_and_clamped():
    g = _single_beam_grid()
    pose = np.array([0.025, 0.125, 0.0])
    # three identical beams in one scan: one update each
    g.integrate(0, pose, np.full(3, 1.0), np.zeros(3), 10.0)
    assert g.logodds[0, 2, 5] == pytest.approx(-0.4)
    for _ in range(50):
        g.integrate(0, pose, np.array([1.0]), np.array([0.0]), 10.0)
    assert g.logodds[0, 2, 5] == pytest.approx(-6.0)
    assert g.logodds[0, 2, 20] == pytest.approx(6.0)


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
    spec = GridSpec(0.0, 0.0, 40, 5, 0.05)
    g = OccupancyGrids(spec, 2, np.ones(spec.shape, bool))
    for i in range(2):
        g.integrate(i, np.array([0.025, 0.125, 0.0]), np.array([1.0]), np.array([0.0]), 10.0)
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
