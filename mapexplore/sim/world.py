"""The physical world: one pymunk space for a batch of robots (which never touch one
another), walls as static polygons, each robot a differential-drive dynamic circle whose
wheel speeds track a (v, ω) setpoint through a PID loop.

The RL action is a setpoint, as in the thesis's control loop (§4.1): the policy says how fast
to go and turn; the low-level controller, limited in acceleration, decides what the wheels do
over the physics substeps of one control period. Contacts with walls are resolved by pymunk's
solver, so a robot at top speed cannot pass through a wall, and each contact is reported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
import pymunk
import pymunk.batch
from pymunk._chipmunk import lib as _cp  # direct accessors: 3-4x cheaper than properties

from mapexplore.floorplan.model import FloorPlan

ROBOT_COLLISION_TYPE = 1
#: From this many robots on, bodies are read and driven with pymunk.batch.
BATCH_IO_MIN_ROBOTS = 4
#: Metres of empty space between the wall sets of robots with their own plans.
SLOT_GAP = 10.0
_READ_FIELDS = (
    pymunk.batch.BodyFields.ANGLE
    | pymunk.batch.BodyFields.VELOCITY
    | pymunk.batch.BodyFields.ANGULAR_VELOCITY
)
_WRITE_FIELDS = pymunk.batch.BodyFields.VELOCITY | pymunk.batch.BodyFields.ANGULAR_VELOCITY
_POSE_FIELDS = pymunk.batch.BodyFields.ANGLE | pymunk.batch.BodyFields.POSITION


@dataclass(frozen=True, slots=True)
class RobotParams:
    """Differential-drive robot; defaults are a TurtleBot3 Burger.

    Args:
        radius: Body radius in metres.
        mass: Body mass in kg.
        max_linear: Largest forward speed in m/s.
        max_angular: Largest turn rate in rad/s.
        max_linear_acc: Acceleration limit of the wheel controller, m/s².
        max_angular_acc: Angular acceleration limit, rad/s².
        allow_reverse: Accept negative linear setpoints (thesis §5.5.1, fix 1).
    """

    radius: float = 0.105
    mass: float = 1.0
    max_linear: float = 0.22
    max_angular: float = 2.84
    max_linear_acc: float = 2.5
    max_angular_acc: float = 12.0
    allow_reverse: bool = False

    def __post_init__(self) -> None:
        for key in ("radius", "mass", "max_linear", "max_angular"):
            if getattr(self, key) <= 0:
                raise ValueError(f"robot.{key} must be positive, got {getattr(self, key)}")

    @property
    def action_low(self) -> np.ndarray:
        return np.array([-self.max_linear if self.allow_reverse else 0.0, -self.max_angular])

    @property
    def action_high(self) -> np.ndarray:
        return np.array([self.max_linear, self.max_angular])


@dataclass(frozen=True, slots=True)
class ControllerParams:
    """PID velocity controller run at every physics substep.

    The controller output is an acceleration, clipped to the robot's limits and integrated
    into the wheel command; the integral term is clamped against wind-up when a wall blocks
    the robot.
    """

    kp: float = 12.0
    ki: float = 0.0
    kd: float = 0.0
    integral_limit: float = 0.2


@dataclass(frozen=True, slots=True)
class WorldParams:
    """Timing of one control step.

    Args:
        control_period: Seconds between two actions (default 0.2 s, 5 Hz).
        physics_dt: Physics substep in seconds; must divide the control period.
    """

    control_period: float = 0.2
    physics_dt: float = 0.05

    @property
    def substeps(self) -> int:
        n = round(self.control_period / self.physics_dt)
        if n < 1 or abs(n * self.physics_dt - self.control_period) > 1e-9:
            raise ValueError(
                f"world.physics_dt ({self.physics_dt}) must divide world.control_period "
                f"({self.control_period})"
            )
        return n


class World:
    """``n`` robots in one pymunk space over a floor plan; robots do not collide with each other.

    All robots share one space (a shape filter puts the robots in one non-colliding group), so
    a batch costs one ``space.step`` per substep, not ``n``. With one plan they share one set
    of static walls. With a plan per robot (a list), robot ``i``'s walls sit at ``offsets[i]``
    in the space, far enough apart that no robot meets another's walls; poses in and out are
    in each plan's own coordinates, and :meth:`set_plan` swaps one robot's walls.

    Args:
        plan: The floor plan, or one per robot.
        n: Number of robots.
        robot: Robot parameters.
        controller: PID gains.
        world: Control period and physics substep.
    """

    def __init__(
        self,
        plan: FloorPlan,
        n: int = 1,
        robot: RobotParams | None = None,
        controller: ControllerParams | None = None,
        world: WorldParams | None = None,
    ) -> None:
        self.per_robot = isinstance(plan, list | tuple)
        plans = list(plan) if self.per_robot else [plan]
        if self.per_robot and len(plans) != n:
            raise ValueError(f"a plan per robot needs {n} plans, got {len(plans)}")
        self.plan = plans[0]
        self.n = n
        self.robot = robot or RobotParams()
        self.world = world or WorldParams()
        self.substeps = self.world.substeps
        self.dt = self.world.physics_dt
        self.controller = controller or ControllerParams()
        self._low, self._high = self.robot.action_low, self.robot.action_high
        r, pid, dt = self.robot, self.controller, self.dt
        self._limits = np.array([
            pid.kp, pid.ki, pid.kd, pid.integral_limit, r.max_linear_acc * dt,
            r.max_angular_acc * dt, -r.max_linear if r.allow_reverse else 0.0, r.max_linear,
            r.max_angular,
        ])  # fmt: skip
        # per robot: wheel command v, ω and PID state (integral, previous error) per channel
        self._state = np.zeros((n, 6))
        self.contact = np.zeros(n, dtype=bool)
        self._touching: set[int] = set()
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)
        self.space.collision_slop = 0.001
        self.offsets = np.zeros((n, 2))
        self._walls: list[list[pymunk.Poly]] = []
        if self.per_robot:
            g = self.plan.grid  # the shared frame of a many-plan source
            self.offsets[:, 0] = np.arange(n) * (g.width * g.resolution + SLOT_GAP)
            for i, p in enumerate(plans):
                self._walls.append(self._add_walls(p, self.offsets[i]))
        else:
            self._walls.append(self._add_walls(self.plan, self.offsets[0]))
        self.bodies: list[pymunk.Body] = []
        self.controls: list[pymunk.Body] = []
        self._index: dict[pymunk.Shape, int] = {}
        for i in range(n):
            self._add_robot(i)

        self._open = [0] * n
        self.space.on_collision(
            ROBOT_COLLISION_TYPE, None, begin=self._contact_began, separate=self._contact_ended
        )
        self._native_order()

    def _add_walls(self, plan: FloorPlan, offset: np.ndarray) -> list[pymunk.Poly]:
        walls = []
        for rect in plan.wall_rectangles + offset:
            wall = pymunk.Poly(self.space.static_body, [tuple(p) for p in rect.tolist()])
            wall.friction = 0.0
            walls.append(wall)
        self.space.add(*walls)
        return walls

    def set_plan(self, i: int, plan: FloorPlan) -> None:
        """Give robot ``i`` the walls of ``plan`` (a world built with a plan per robot)."""
        if not self.per_robot:
            raise RuntimeError("set_plan needs a world built with a plan per robot")
        self.space.remove(*self._walls[i])
        self._walls[i] = self._add_walls(plan, self.offsets[i])

    # Contacts are tracked by their begin/separate events (once per contact, not per substep):
    # a robot touched a wall during a step if a contact began in it or one was still open at
    # its end. Bound methods, not closures, so that a world pickles with its space.
    def _contact_began(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        i = self._robot_of(arbiter)
        self._open[i] += 1
        self._touching.add(i)

    def _contact_ended(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        i = self._robot_of(arbiter)
        self._open[i] = max(self._open[i] - 1, 0)

    def _robot_of(self, arbiter: pymunk.Arbiter) -> int:
        a, b = arbiter.shapes
        return self._index[a] if a in self._index else self._index[b]

    def _add_robot(self, i: int) -> None:
        r = self.robot
        body = pymunk.Body(r.mass, pymunk.moment_for_circle(r.mass, 0.0, r.radius))
        shape = pymunk.Circle(body, r.radius)
        shape.friction = 0.0
        shape.elasticity = 0.0
        shape.collision_type = ROBOT_COLLISION_TYPE
        shape.filter = pymunk.ShapeFilter(group=1)  # robots never touch each other
        # The wheels: a kinematic control body whose velocity is the wheel command, tied to
        # the robot by velocity-only joints of bounded force (pymunk's "tank" pattern). The
        # wheels cannot push through a wall (contacts are hard constraints) and the joints
        # stop sideways sliding except where a wall pushes.
        control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        pivot = pymunk.PivotJoint(control, body, (0, 0), (0, 0))
        pivot.max_bias = 0.0
        pivot.max_force = r.mass * 10.0  # 10 m/s², above the controller's limit
        gear = pymunk.GearJoint(control, body, 0.0, 1.0)
        gear.max_bias = 0.0
        gear.max_force = body.moment * 50.0
        self.space.add(body, shape, control, pivot, gear)
        self.bodies.append(body)
        self.controls.append(control)
        self._index[shape] = i

    # ------------------------------------------------------------------ state
    def poses(self) -> np.ndarray:
        """True poses ``(n, 3)``: x, y in metres and yaw wrapped to ``[-pi, pi)``."""
        if self.n >= BATCH_IO_MIN_ROBOTS:
            buf = self._buf
            buf.clear()
            pymunk.batch.get_space_bodies(self.space, _POSE_FIELDS, buf)
            native = np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(-1, 3)
            out = native[self._robot_rows][:, [1, 2, 0]]  # angle, x, y -> x, y, angle
        else:
            out = np.empty((self.n, 3))
            for i, b in enumerate(self.bodies):
                out[i, :2] = b.position
                out[i, 2] = b.angle
        if self.per_robot:
            out[:, :2] -= self.offsets
        out[:, 2] = (out[:, 2] + math.pi) % (2 * math.pi) - math.pi
        return out

    def place(self, idx: np.ndarray, poses: np.ndarray) -> None:
        """Teleport robots ``idx`` to ``poses`` at rest and reset their controllers."""
        for i, pose in zip(idx, poses, strict=True):
            b = self.bodies[i]
            x, y = pose[0] + self.offsets[i, 0], pose[1] + self.offsets[i, 1]
            b.position = (float(x), float(y))
            b.angle = float(pose[2])
            b.velocity = (0.0, 0.0)
            b.angular_velocity = 0.0
            self.controls[i].velocity = (0.0, 0.0)
            self.controls[i].angular_velocity = 0.0
            self.space.reindex_shapes_for_body(b)
            self._state[i] = 0.0
            self.contact[i] = False

    # ------------------------------------------------------------------ body I/O
    # Two ways to read the bodies and drive the wheels, same data: one C call per body
    # property (cheapest for a few robots), or pymunk.batch's one call for every body of the
    # space (cheapest for many: ~6 µs a call whatever the count, against ~1 µs per robot).
    def _measure_each(self) -> np.ndarray:
        get_angle, get_vel, get_w = (
            _cp.cpBodyGetAngle,
            _cp.cpBodyGetVelocity,
            _cp.cpBodyGetAngularVelocity,
        )
        rows = []
        for body in self._raw_bodies:
            vel = get_vel(body)
            rows.append((get_angle(body), vel.x, vel.y, get_w(body)))
        return np.array(rows)

    def _drive_each(self, wheels: np.ndarray) -> None:
        set_vel, set_w = _cp.cpBodySetVelocity, _cp.cpBodySetAngularVelocity
        for control, (vx, vy, w) in zip(self._raw_controls, wheels.tolist(), strict=True):
            set_vel(control, (vx, vy))
            set_w(control, w)

    def _measure_batch(self) -> np.ndarray:
        buf = self._buf
        buf.clear()
        pymunk.batch.get_space_bodies(self.space, _READ_FIELDS, buf)
        native = np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(-1, 4)
        self._native = native
        return native[self._robot_rows]

    def _drive_batch(self, meas: np.ndarray, wheels: np.ndarray) -> None:
        out = self._out_arr  # shared with self._out: written in place, no copies
        out[:] = self._native[:, 1:]  # robots keep their own velocities
        out[self._control_rows] = wheels
        pymunk.batch.set_space_bodies(self.space, _WRITE_FIELDS, self._out)

    def __getstate__(self) -> dict:
        """Pickle without pymunk's raw body pointers and batch buffers (rebuilt on load)."""
        raw = ("_raw_bodies", "_raw_controls", "_buf", "_out", "_out_arr")
        return {k: v for k, v in self.__dict__.items() if k not in raw}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        # pymunk does not pickle its contact cache: contacts open at the snapshot begin again
        # on the next step, so they are counted afresh
        self._open = [0] * self.n
        self._touching = set()
        self._native_order()

    def _native_order(self) -> None:
        """Rows of robots and control bodies in pymunk's native body order."""
        self._raw_bodies = [b._body for b in self.bodies]
        self._raw_controls = [c._body for c in self.controls]
        self._buf, self._out = pymunk.batch.Buffer(), pymunk.batch.Buffer()
        pymunk.batch.get_space_bodies(self.space, pymunk.batch.BodyFields.BODY_ID, self._buf)
        ids = np.frombuffer(self._buf.int_buf(), dtype=np.int64).tolist()
        row = {bid: i for i, bid in enumerate(ids)}
        self._robot_rows = np.array([row[b.id] for b in self.bodies])
        self._control_rows = np.array([row[c.id] for c in self.controls])
        self._out_arr = np.zeros((len(ids), 3))
        self._out.set_float_buf(self._out_arr)
        n = len(self.bodies)
        if (self._robot_rows == np.arange(0, 2 * n, 2)).all() and (
            self._control_rows == np.arange(1, 2 * n, 2)
        ).all():  # the usual native order (robot, wheels, robot, ...): slices, not gathers
            self._robot_rows, self._control_rows = slice(0, 2 * n, 2), slice(1, 2 * n, 2)

    @property
    def command(self) -> np.ndarray:
        """The wheel-level command ``(n, 2)`` after acceleration limits."""
        return self._state[:, :2].copy()

    # ------------------------------------------------------------------ dynamics
    def step(self, setpoints: np.ndarray) -> np.ndarray:
        """Advance one control period towards ``setpoints`` ``(n, 2)``; return contact flags.

        At every substep each robot's PID (:func:`_pid_substep`, compiled, all robots at
        once) turns the speed error into an acceleration, clipped to the robot's limits and
        integrated into the wheel command; pymunk's C accessors read the bodies and set the
        wheels' control bodies.
        """
        target = np.clip(setpoints, self._low, self._high)
        dt, limits = self.dt, self._limits
        self._touching.clear()
        space_step, space = _cp.cpSpaceStep, self.space._space
        batched = self.n >= BATCH_IO_MIN_ROBOTS
        for _ in range(self.substeps):
            meas = self._measure_batch() if batched else self._measure_each()
            wheels = _pid_substep(self._state, meas, target, dt, limits)
            if batched:
                self._drive_batch(meas, wheels)
            else:
                self._drive_each(wheels)
            # Space.step's Python wrapper only manages adds/removals queued during a step;
            # nothing is added or removed here, so call the solver directly.
            space_step(space, dt)
        self.contact = np.array(self._open, dtype=bool)
        self.contact[list(self._touching)] = True
        return self.contact


@numba.njit(cache=True, nogil=True)
def _pid_substep(state, meas, target, dt, limits):  # pragma: no cover - compiled
    """One controller substep for all robots; returns the wheel velocities ``(n, 3)``.

    ``state`` rows are ``[v, w, int_v, prev_v, int_w, prev_w]`` (updated in place), ``meas``
    rows ``[angle, vx, vy, ω]`` of each body, ``target`` rows the ``(v, ω)`` setpoints and
    ``limits`` ``[kp, ki, kd, integral_limit, dv_max, dw_max, v_lo, v_hi, w_hi]``.
    """
    kp, ki, kd, lim, dv_max, dw_max, v_lo, v_hi, w_hi = limits
    out = np.empty((state.shape[0], 3))
    for i in range(state.shape[0]):
        st = state[i]
        c, s = math.cos(meas[i, 0]), math.sin(meas[i, 0])
        # forward speed
        e = target[i, 0] - (meas[i, 1] * c + meas[i, 2] * s)
        st[2] = min(max(st[2] + e * dt, -lim), lim)
        acc = kp * e + ki * st[2] + kd * (e - st[3]) / dt
        st[3] = e
        st[0] = min(max(st[0] + min(max(acc * dt, -dv_max), dv_max), v_lo), v_hi)
        # turn rate
        e = target[i, 1] - meas[i, 3]
        st[4] = min(max(st[4] + e * dt, -lim), lim)
        acc = kp * e + ki * st[4] + kd * (e - st[5]) / dt
        st[5] = e
        st[1] = min(max(st[1] + min(max(acc * dt, -dw_max), dw_max), -w_hi), w_hi)
        out[i, 0] = st[0] * c
        out[i, 1] = st[0] * s
        out[i, 2] = st[1]
    return out
