from __future__ import annotations

import numpy as np
import pytest
from conftest import room_walls

from mapexplore.floorplan.model import FloorPlan, Start
from mapexplore.sim.world import RobotParams, World, WorldParams


def room_plan(w=3.0, h=2.0):
    return FloorPlan("room", np.array(room_walls(w, h), float), (Start("a", 1.0, 1.0, 0.0),))


def test_robot_cannot_leave_closed_room_at_full_speed():
    plan = room_plan()
    world = World(plan, n=4)
    world.place(np.arange(4), np.array([[1.0, 1.0, a] for a in (0.0, 1.0, 2.0, 3.0)]))
    rng = np.random.default_rng(0)
    r = world.robot.radius
    soft = 0.01  # contacts are resolved by the solver: at most a centimetre of overlap
    lo = np.array([0.025 + r, 0.025 + r]) - soft
    hi = np.array([3.0 - 0.025 - r, 2.0 - 0.025 - r]) + soft
    contacts = 0
    for _ in range(3000):
        sp = np.column_stack([np.full(4, 0.22), rng.uniform(-0.5, 0.5, 4)])
        contacts += world.step(sp).sum()
        p = world.poses()[:, :2]
        assert np.all(p >= lo) and np.all(p <= hi), p
    assert contacts > 100  # it did hit the walls, often


def test_wall_stops_robot_and_reports_contact():
    world = World(room_plan(), n=1)
    world.place(np.array([0]), np.array([[1.0, 1.0, 0.0]]))
    for _ in range(100):
        contact = world.step(np.array([[0.22, 0.0]]))
    x = world.poses()[0, 0]
    face = 3.0 - 0.025
    assert x == pytest.approx(face - world.robot.radius, abs=0.005)
    assert contact[0]


def test_no_contact_in_open_space_and_speed_tracks_setpoint():
    world = World(room_plan(6.0, 6.0), n=1)
    world.place(np.array([0]), np.array([[1.0, 3.0, 0.0]]))
    x0 = world.poses()[0, 0]
    for _ in range(10):
        contact = world.step(np.array([[0.2, 0.0]]))
        assert not contact[0]
    assert world.command[0, 0] == pytest.approx(0.2, abs=1e-3)
    # 10 steps of 0.2 s at 0.2 m/s, less the acceleration phase
    assert world.poses()[0, 0] - x0 == pytest.approx(0.4, abs=0.02)


def test_acceleration_is_limited():
    world = World(
        room_plan(6.0, 6.0),
        n=1,
        robot=RobotParams(max_linear_acc=0.5),
        world=WorldParams(control_period=0.2, physics_dt=0.05),
    )
    world.place(np.array([0]), np.array([[1.0, 3.0, 0.0]]))
    world.step(np.array([[0.22, 0.0]]))
    assert world.command[0, 0] == pytest.approx(0.5 * 0.2, abs=1e-9)


def test_reverse_only_when_allowed():
    for allow, sign in ((False, 0), (True, -1)):
        world = World(room_plan(6.0, 6.0), n=1, robot=RobotParams(allow_reverse=allow))
        world.place(np.array([0]), np.array([[3.0, 3.0, 0.0]]))
        for _ in range(10):
            world.step(np.array([[-0.2, 0.0]]))
        dx = world.poses()[0, 0] - 3.0
        assert np.sign(round(dx, 6)) == sign


def test_physics_dt_must_divide_control_period():
    with pytest.raises(ValueError, match="must divide"):
        World(room_plan(), world=WorldParams(control_period=0.2, physics_dt=0.03))


def test_batched_body_io_matches_per_body_io():
    # n >= BATCH_IO_MIN_ROBOTS reads and drives bodies with pymunk.batch; fewer, one by one.
    from mapexplore.sim.world import BATCH_IO_MIN_ROBOTS

    plan = room_plan(4.0, 3.0)
    n = BATCH_IO_MIN_ROBOTS
    starts = np.array([[1.0 + 0.5 * i, 1.5, 0.3 * i] for i in range(n)])
    many = World(plan, n=n)
    many.place(np.arange(n), starts)
    singles = [World(plan, n=1) for _ in range(n)]
    for i, w in enumerate(singles):
        w.place(np.array([0]), starts[i : i + 1])
    rng = np.random.default_rng(2)
    for _ in range(150):
        sp = np.column_stack([rng.uniform(0, 0.22, n), rng.uniform(-2.0, 2.0, n)])
        c_many = many.step(sp)
        c_one = [w.step(sp[i : i + 1])[0] for i, w in enumerate(singles)]
        assert list(c_many) == c_one
    one = np.vstack([w.poses() for w in singles])
    np.testing.assert_allclose(many.poses(), one, atol=1e-9)
