"""TorchRL transforms that add SLAM state to the env's raw sensor data.

:class:`MappingTransform` is the seam between the simulator and everything downstream: it
feeds ``scan``, ``odom_pose`` and ``true_pose`` to a mapper and writes the mapper's pose
estimate, map completeness and map entropy (and, on request, the published map itself).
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

SLAM_POSE, COMPLETENESS, ENTROPY, SLAM_MAP = (
    "slam_pose",
    "map_completeness",
    "map_entropy",
    "slam_map",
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

    The mapper is built lazily from the parent env (its floor plan, batch and lidar), so the
    transform can be declared before it is attached.
    """

    def __init__(self, mapper_factory: MapperFactory, emit_map: bool = False) -> None:
        super().__init__(in_keys=[SCAN, ODOM_POSE, TRUE_POSE], out_keys=self._out(emit_map))
        self.mapper_factory = mapper_factory
        self.emit_map = emit_map
        self._mapper = None

    @staticmethod
    def _out(emit_map: bool) -> list[str]:
        keys = [SLAM_POSE, COMPLETENESS, ENTROPY]
        return [*keys, SLAM_MAP] if emit_map else keys

    # ------------------------------------------------------------------ helpers
    @property
    def _env(self):
        env = self.parent
        while env is not None and not hasattr(env, "plan"):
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
        }
        if self.emit_map:
            maps = np.stack([m.ternary(i) for i in range(m.n)])
            values[SLAM_MAP] = maps.reshape(*b, *maps.shape[1:])
        for key, value in values.items():
            t = torch.from_numpy(value)
            td.set(key, t if dev is None or dev.type == "cpu" else t.to(dev))
        return td

    # ------------------------------------------------------------------ torchrl hooks
    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        m = self.mapper
        idx = np.arange(m.n)
        if tensordict is not None and "_reset" in tensordict.keys():
            idx = np.nonzero(tensordict.get("_reset").reshape(m.n).cpu().numpy())[0]
        if len(idx):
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
        if self.emit_map:
            h, w = self.plan.grid.shape
            observation_spec[SLAM_MAP] = Bounded(-1, 100, (*b, h, w), dtype=torch.int8)
        return observation_spec
