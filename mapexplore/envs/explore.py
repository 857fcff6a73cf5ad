"""The TorchRL environment: robots in a floor plan, returning raw sensor data.

The env itself only simulates: physics, lidar and odometry. Mapping is a transform over its
outputs (:class:`mapexplore.envs.transforms.MappingTransform`), so that a SLAM that also
estimates the pose can replace the ground-truth mapper without touching the env.

It is natively batched: ``num_envs=None`` gives ``batch_size=[]`` (one robot), an integer
``N`` gives ``batch_size=[N]`` with one pymunk space for the whole batch (robots do not
collide with one another) and one numba lidar call for all of them. Partial resets through
``"_reset"`` reset only the flagged robots.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Bounded, Composite, Unbounded
from torchrl.envs import EnvBase

from mapexplore.floorplan.model import FloorPlan
from mapexplore.floorplan.sources import PlanSource, open_source
from mapexplore.sensors.lidar import Lidar, LidarParams
from mapexplore.sensors.odometry import Odometry, OdometryParams
from mapexplore.sim.world import ControllerParams, RobotParams, World, WorldParams

#: Keys written by the env.
SCAN, ODOM_POSE, TRUE_POSE, CONTACT, START_ID, PLAN_ID = (
    "scan",
    "odom_pose",
    "true_pose",
    "contact",
    "start_id",
    "plan_id",
)


@dataclass(frozen=True)
class SimParams:
    """Everything physical about the simulation, fed from ``conf/env``."""

    robot: RobotParams = field(default_factory=RobotParams)
    controller: ControllerParams = field(default_factory=ControllerParams)
    world: WorldParams = field(default_factory=WorldParams)
    lidar: LidarParams = field(default_factory=LidarParams)
    odometry: OdometryParams = field(default_factory=OdometryParams)


class StartSampler:
    """Chooses start poses: one named start, a list cycled in order, or random poses.

    Args:
        plan: The floor plan.
        start: A start name, a list of names (cycled per reset), ``"first"`` (the plan's
            first start, its training start), ``"all"`` (every start, in order),
            ``"uniform"`` (a start drawn uniformly, with random yaw, as the thesis's
            random-start experiment) or ``"random"`` (any free pose with enough clearance,
            random yaw).
        robot_radius: Clearance required for random poses.
    """

    def __init__(self, plan: FloorPlan, start: str | list[str], robot_radius: float) -> None:
        self.plan = plan
        self.mode = "named"
        if start == "all":
            names = [s.name for s in plan.starts]
        elif start == "first":
            names = [plan.starts[0].name]
        elif start in ("uniform", "random"):
            self.mode, names = str(start), [s.name for s in plan.starts]
        elif isinstance(start, str):
            names = [start]
        else:
            names = list(start)
        self.starts = [plan.start(n) for n in names]
        self._count = 0
        if self.mode == "random":
            ok = plan.free_mask & (plan.clearance >= robot_radius + 0.1)
            rows, cols = np.nonzero(ok)
            xs, ys = plan.grid.cell_centres()
            self._free = np.stack([xs[cols], ys[rows]], axis=1)

    def restart(self) -> None:
        """Begin the cycle of named starts again (on reseeding)."""
        self._count = 0

    def index(self, name: str) -> int:
        """Index of start ``name`` in the plan (-1 for a random pose)."""
        names = [s.name for s in self.plan.starts]
        return names.index(name) if name in names else -1

    def sample(self, rng: np.random.Generator) -> tuple[np.ndarray, str]:
        """Return a pose ``(3,)`` and the name of the start it came from."""
        if self.mode == "random":
            xy = self._free[rng.integers(len(self._free))]
            return np.array([xy[0], xy[1], rng.uniform(-math.pi, math.pi)]), "random"
        if self.mode == "uniform":
            s = self.starts[rng.integers(len(self.starts))]
            return np.array([s.x, s.y, rng.uniform(-math.pi, math.pi)]), s.name
        s = self.starts[self._count % len(self.starts)]
        self._count += 1
        return s.as_array(), s.name


class RobotBatch:
    """The simulation core shared by the TorchRL and the Gymnasium envs, in numpy.

    Physics, lidar, odometry, plan and start selection for ``n`` robots; no torch, no mapping.
    With a many-plan source (:mod:`mapexplore.floorplan.sources`) each robot draws its own
    plan at each of its resets, before its start.

    Args:
        plan: The floor plan, or a plan source.
        n: Number of robots.
        sim: Physical parameters.
        start: Start selection, see :class:`StartSampler`.
        seed: Seed of the generator used for noise, plan draws and random starts.
    """

    #: Start samplers kept for the plans of a list source (a generated plan's is rebuilt).
    SAMPLER_CACHE = 4096

    def __init__(
        self,
        plan: FloorPlan | PlanSource,
        n: int,
        sim: SimParams,
        start: str | list[str],
        seed: int | None,
    ) -> None:
        self.source = open_source(plan)
        self.n, self.sim, self.start = n, sim, start
        self.rng = np.random.default_rng(seed)
        self.plan_rng = _plan_rng(seed)
        self._samplers: dict[str, StartSampler] = {}
        first = [self.source.draw(self.plan_rng) for _ in range(n if self.source.varies else 1)]
        self.plan_ids = np.array([pid for pid, _ in first] * (1 if self.source.varies else n))
        if self.source.varies:
            self.plans = [plan for _, plan in first]
            self.world = World(self.plans, n, sim.robot, sim.controller, sim.world)
            self.lidar = Lidar([p.wall_edges for p in self.plans], sim.lidar)
        else:
            self.plans = [first[0][1]] * n
            self.world = World(self.plans[0], n, sim.robot, sim.controller, sim.world)
            self.lidar = Lidar(self.plans[0].wall_edges, sim.lidar)
        self.samplers = [self._sampler(p) for p in self.plans]
        self.odometry = Odometry(n, sim.odometry)
        self.start_names = [""] * n

    @property
    def plan(self) -> FloorPlan:
        """Robot 0's plan (with one plan for every robot, that plan)."""
        return self.plans[0]

    def _sampler(self, plan: FloorPlan) -> StartSampler:
        if not self.source.finite:  # a fresh generated plan: nothing to keep
            return StartSampler(plan, self.start, self.sim.robot.radius)
        sampler = self._samplers.get(plan.name)
        if sampler is None or sampler.plan is not plan:
            if len(self._samplers) >= self.SAMPLER_CACHE:
                self._samplers.clear()
            sampler = StartSampler(plan, self.start, self.sim.robot.radius)
            self._samplers[plan.name] = sampler
        return sampler

    def seed(self, seed: int | None) -> None:
        """Reseed noise, plan draws and start selection: the same seed, the same episodes."""
        self.rng = np.random.default_rng(seed)
        self.plan_rng = _plan_rng(seed)
        for sampler in self._samplers.values():
            sampler.restart()

    def _redraw(self, i: int) -> None:
        self.plan_ids[i], plan = self.source.draw(self.plan_rng)
        self.plans[i] = plan
        self.world.set_plan(i, plan)
        self.lidar.assign(i, plan.wall_edges)
        self.samplers[i] = self._sampler(plan)

    def reset(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Place robots ``idx`` at new starts (in new plans, for a many-plan source); return
        ``(scan, odom, true)`` of all robots."""
        if len(idx):
            poses = np.empty((len(idx), 3))
            for j, i in enumerate(idx):
                if self.source.varies:
                    self._redraw(int(i))
                poses[j], self.start_names[i] = self.samplers[i].sample(self.rng)
            self.world.place(idx, poses)
            self.odometry.reset(idx, poses)
        true = self.world.poses()
        return self.lidar.scan(true, self.rng), self.odometry.pose.copy(), true

    def step(self, setpoints: np.ndarray) -> tuple[np.ndarray, ...]:
        """Apply ``(n, 2)`` setpoints for one control period; return scan, odom, true, contact."""
        contact = self.world.step(setpoints)
        true = self.world.poses()
        odom = self.odometry.update(true, self.rng)
        return self.lidar.scan(true, self.rng), odom, true, contact


class ExploreEnv(EnvBase):
    """Robots with a 360° lidar in a floor plan.

    Observations: ``scan`` (num_beams ranges, metres), ``odom_pose`` (x, y, yaw from
    odometry), ``true_pose`` (for metrics only), ``contact`` (touched a wall during the step),
    ``start_id`` (index into the plan's starts of the episode's start, -1 for a random pose),
    ``plan_id`` (the episode's plan, named by ``source.describe(plan_id)``).
    Action: ``(v, ω)`` setpoint, bounded by the robot's limits. The reward is zero: rewards
    are transforms (:mod:`mapexplore.rewards`). The env never ends an episode by itself;
    episode rules are transforms too.

    Args:
        plan: The floor plan, or a plan source (each robot its own plan, redrawn at its resets).
        num_envs: ``None`` for one robot with ``batch_size=[]``, else the batch size.
        sim: Physical parameters.
        start: Start selection, see :class:`StartSampler`.
        seed: Seed of the env's generator (noise and random starts).
        device: Torch device of the output tensors.
    """

    def __init__(
        self,
        plan: FloorPlan | PlanSource,
        num_envs: int | None = None,
        sim: SimParams | None = None,
        start: str | list[str] = "all",
        seed: int | None = 0,
        device: str | torch.device = "cpu",
    ) -> None:
        batch = torch.Size([]) if num_envs is None else torch.Size([num_envs])
        super().__init__(device=device, batch_size=batch)
        self.sim = sim or SimParams()
        self.n = 1 if num_envs is None else int(num_envs)
        self.robots = RobotBatch(plan, self.n, self.sim, start, seed)
        self._start_ids = np.full(self.n, -1, dtype=np.int64)
        self._make_specs()

    @property
    def source(self) -> PlanSource:
        """Where the robots' plans come from."""
        return self.robots.source

    @property
    def plan(self) -> FloorPlan:
        """Robot 0's current plan; with one plan for every robot, that plan. Every plan of the
        env shares its raster (``plan.grid``)."""
        return self.robots.plan

    @property
    def plans(self) -> list[FloorPlan]:
        """Each robot's current plan."""
        return self.robots.plans

    @property
    def start_names(self) -> list[str]:
        """Name of the start each robot began its current episode from."""
        return self.robots.start_names

    # ---------------------------------------------------------------- specs
    def _make_specs(self) -> None:
        b, nb = self.batch_size, self.sim.lidar.num_beams
        lp, rp = self.sim.lidar, self.sim.robot
        self.observation_spec = Composite(
            {
                SCAN: Bounded(lp.min_range, lp.max_range, (*b, nb), dtype=torch.float32),
                ODOM_POSE: Unbounded((*b, 3), dtype=torch.float32),
                TRUE_POSE: Unbounded((*b, 3), dtype=torch.float32),
                CONTACT: Binary(n=1, shape=(*b, 1), dtype=torch.bool),
                START_ID: Unbounded((*b, 1), dtype=torch.int64),
                PLAN_ID: Unbounded((*b, 1), dtype=torch.int64),
            },
            shape=b,
        )
        self.action_spec = Bounded(
            torch.tensor(rp.action_low, dtype=torch.float32).expand(*b, 2),
            torch.tensor(rp.action_high, dtype=torch.float32).expand(*b, 2),
            (*b, 2),
            dtype=torch.float32,
        )
        self.reward_spec = Unbounded((*b, 1), dtype=torch.float32)

    # ---------------------------------------------------------------- core
    def _set_seed(self, seed: int | None) -> None:
        self.robots.seed(seed)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        idx = np.arange(self.n)
        if tensordict is not None and "_reset" in tensordict.keys():
            idx = np.nonzero(tensordict.get("_reset").reshape(self.n).cpu().numpy())[0]
        scan, odom, true = self.robots.reset(idx)
        robots = self.robots
        for i in idx:
            self._start_ids[i] = robots.samplers[i].index(robots.start_names[i])
        return self._pack(scan, odom, true, np.zeros(self.n, dtype=bool), None)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action").cpu().numpy().reshape(self.n, 2).astype(np.float64)
        scan, odom, true, contact = self.robots.step(action)
        return self._pack(scan, odom, true, contact, np.zeros(self.n, dtype=np.float32))

    def _pack(
        self,
        scan: np.ndarray,
        odom: np.ndarray,
        true: np.ndarray,
        contact: np.ndarray,
        reward: np.ndarray | None,
    ) -> TensorDict:
        # Shape in numpy and convert each array once: every torch call costs microseconds.
        b = tuple(self.batch_size)
        as_t = torch.from_numpy
        out = {
            SCAN: as_t(np.asarray(scan, dtype=np.float32).reshape(*b, -1)),  # no copy
            ODOM_POSE: as_t(odom.astype(np.float32).reshape(*b, 3)),
            TRUE_POSE: as_t(true.astype(np.float32).reshape(*b, 3)),
            CONTACT: as_t(contact.reshape(*b, 1)),
            START_ID: as_t(self._start_ids.reshape(*b, 1).copy()),
            PLAN_ID: as_t(self.robots.plan_ids.reshape(*b, 1).copy()),
            "done": as_t(np.zeros((*b, 1), dtype=bool)),
            "terminated": as_t(np.zeros((*b, 1), dtype=bool)),
        }
        if reward is not None:
            out["reward"] = as_t(reward.reshape(*b, 1))
        return TensorDict(out, batch_size=self.batch_size, device=self.device)


def _plan_rng(seed: int | None) -> np.random.Generator:
    """Plan draws have a stream of their own, so a seed gives the same sequence of plans
    however long the episodes in them ran (noise and starts draw from the other)."""
    return np.random.default_rng(None if seed is None else [int(seed), 1])
