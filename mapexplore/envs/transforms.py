"""TorchRL transforms that add SLAM state to the env's raw sensor data.

:class:`MappingTransform` is the seam between the simulator and everything downstream: it
feeds ``scan``, ``odom_pose`` and ``true_pose`` to a mapper and writes the mapper's pose
estimate, map completeness, map entropy and ``slam_n_eff`` (a particle filter's effective
sample size, 1 otherwise), and on request the published map itself.
Rewards, features and the frontier explorer read these keys and nothing else of the mapper.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs.transforms import Transform

from mapexplore.envs.explore import ODOM_POSE, SCAN, TRUE_POSE
from mapexplore.floorplan.model import FloorPlan
from mapexplore.sensors.lidar import LidarParams

SLAM_POSE, COMPLETENESS, ENTROPY, SLAM_MAP, LOCAL_MAP, N_EFF = (
    "slam_pose",
    "map_completeness",
    "map_entropy",
    "slam_map",
    "local_map",
    "slam_n_eff",
)

MapperFactory = Callable[..., object]


class MappingTransform(Transform):
    """Run a mapper on every reset and step of the parent env.

    Args:
        mapper_factory: Called as ``mapper_factory(plan=..., n=..., lidar=...)``; returns a
            mapper with the interface of :class:`mapexplore.slam.mappers.PoseMapper` (a
            Hydra ``_partial_`` of ``conf/slam/*.yaml`` is such a factory).
        emit_map: Also write the published ternary map (int8, ``-1``/``0``/``100``) as
            ``slam_map`` of shape ``(*batch, H, W)``.
        local_map_size: If positive, also write ``local_map``: the published map's
            probabilities (eq. 2.23: unknown 0.5, free 0, occupied 1) in a square of this many
            cells centred on the pose estimate, axis-aligned, outside the grid unknown.
        local_map_stride: Average blocks of this many cells (a 64-cell window with stride 2
            is a 32 x 32 input for a CNN); must divide ``local_map_size``.

    The mapper is built lazily from the parent env (its floor plan, batch and lidar), so the
    transform can be declared before it is attached.
    """

    def __init__(
        self,
        mapper_factory: MapperFactory,
        emit_map: bool = False,
        local_map_size: int = 0,
        local_map_stride: int = 1,
    ) -> None:
        if (
            local_map_size < 0
            or local_map_stride < 1
            or (local_map_size and local_map_size % local_map_stride)
        ):
            raise ValueError(
                "local_map_size must be >= 0 and a multiple of local_map_stride (>= 1), got "
                f"{local_map_size} and {local_map_stride}"
            )
        keys = [SLAM_POSE, COMPLETENESS, ENTROPY]
        keys += [SLAM_MAP] if emit_map else []
        keys += [LOCAL_MAP] if local_map_size else []
        super().__init__(in_keys=[SCAN, ODOM_POSE, TRUE_POSE], out_keys=keys)
        self.mapper_factory = mapper_factory
        self.emit_map = emit_map
        self.local_size, self.local_stride = local_map_size, local_map_stride
        self._mapper = None

    def local_maps(self) -> np.ndarray:
        """``(n, size/stride, size/stride)`` float32 crops of each published map."""
        from mapexplore.slam.grid import probabilities

        m, size, k = self.mapper, self.local_size, self.local_stride
        spec = self.plan.grid
        out = np.empty((m.n, size // k, size // k), dtype=np.float32)
        for i in range(m.n):
            row, col = spec.world_to_cell(m.pose[i, 0], m.pose[i, 1])
            r0, c0 = row - size // 2, col - size // 2
            window = np.full((size, size), 0.5)
            t = m.ternary(i)
            rs, re = max(r0, 0), min(r0 + size, spec.height)
            cs, ce = max(c0, 0), min(c0 + size, spec.width)
            if rs < re and cs < ce:
                window[rs - r0 : re - r0, cs - c0 : ce - c0] = probabilities(t[rs:re, cs:ce])
            out[i] = window.reshape(size // k, k, size // k, k).mean(axis=(1, 3))
        return out

    # ------------------------------------------------------------------ helpers
    @property
    def _env(self):
        from mapexplore.envs.explore import ExploreEnv

        env = self.parent
        while env is not None and not isinstance(env, ExploreEnv):
            env = getattr(env, "base_env", None)
        if env is None:
            raise RuntimeError("MappingTransform must be attached to an ExploreEnv")
        return env

    @property
    def plan(self) -> FloorPlan:
        return self._env.plan

    @property
    def mapper(self):
        if self._mapper is None:
            env = self._env
            lidar: LidarParams = env.sim.lidar
            self._mapper = self.mapper_factory(plan=env.plan, n=env.n, lidar=lidar)
            if env.source.varies:
                self._mapper.use_plans(env.plans)
        return self._mapper

    def _batch(self, td: TensorDictBase) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = self.mapper.n
        scan = td.get(SCAN).cpu().numpy().reshape(n, -1)  # float32 is fine for the kernel
        return (
            scan,
            *(
                td.get(k).cpu().numpy().reshape(n, 3).astype(np.float64)
                for k in (ODOM_POSE, TRUE_POSE)
            ),
        )

    def _write(self, td: TensorDictBase) -> TensorDictBase:
        m = self.mapper
        b, dev = tuple(td.batch_size), td.device
        values = {
            SLAM_POSE: m.pose.astype(np.float32).reshape(*b, 3),
            COMPLETENESS: m.completeness().astype(np.float32).reshape(*b, 1),
            ENTROPY: m.entropy().astype(np.float32).reshape(*b, 1),
            N_EFF: m.n_eff().astype(np.float32).reshape(*b, 1),
        }
        if self.emit_map:
            maps = np.stack([m.ternary(i) for i in range(m.n)])
            values[SLAM_MAP] = maps.reshape(*b, *maps.shape[1:])
        if self.local_size:
            crops = self.local_maps()
            values[LOCAL_MAP] = crops.reshape(*b, *crops.shape[1:])
        on_cpu = dev is None or dev.type == "cpu"
        tensors = {
            k: torch.from_numpy(v) if on_cpu else torch.from_numpy(v).to(dev)
            for k, v in values.items()
        }
        return td.update(tensors)  # one update: cheaper than a set per key

    # ------------------------------------------------------------------ torchrl hooks
    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        m = self.mapper
        idx = np.arange(m.n)
        if tensordict is not None and "_reset" in tensordict.keys():
            idx = np.nonzero(tensordict.get("_reset").reshape(m.n).cpu().numpy())[0]
        if len(idx):
            env = self._env
            if env.source.varies:  # the robots reset have new plans
                m.use_plans([env.plans[i] for i in idx], idx)
            scan, odom, true = self._batch(tensordict_reset)
            m.reset(idx, scan[idx], odom[idx], true[idx])
        return self._write(tensordict_reset)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        self.mapper.update(*self._batch(next_tensordict))
        return self._write(next_tensordict)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        raise RuntimeError("MappingTransform is stateful and only runs inside an environment")

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        b = observation_spec.shape
        observation_spec[SLAM_POSE] = Unbounded((*b, 3), dtype=torch.float32)
        observation_spec[COMPLETENESS] = Bounded(0.0, 1.0, (*b, 1), dtype=torch.float32)
        observation_spec[ENTROPY] = Unbounded((*b, 1), dtype=torch.float32)
        observation_spec[N_EFF] = Unbounded((*b, 1), dtype=torch.float32)
        if self.emit_map:
            h, w = self.plan.grid.shape
            observation_spec[SLAM_MAP] = Bounded(-1, 100, (*b, h, w), dtype=torch.int8)
        if self.local_size:
            s = self.local_size // self.local_stride
            observation_spec[LOCAL_MAP] = Bounded(0.0, 1.0, (*b, s, s), dtype=torch.float32)
        return observation_spec
