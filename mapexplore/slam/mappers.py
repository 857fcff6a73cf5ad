"""Mappers: what turns scans and odometry into a map and a pose estimate.

Every mapper has the same seam, used by :class:`mapexplore.envs.transforms.MappingTransform`:
``reset(idx, scans, odom_poses, true_poses)``, ``update(scans, odom_poses, true_poses)``, and
afterwards ``pose`` (the estimate, ``(n, 3)``), ``completeness()``, ``entropy()``,
``n_eff()`` (effective sample size; 1 for a single hypothesis) and ``ternary(i)``. A mapper
that localises (the particle filter) fills ``pose`` with its own
estimate; the ones here take it from a given source.
"""

from __future__ import annotations

import numpy as np

from mapexplore.floorplan.model import FloorPlan
from mapexplore.sensors.lidar import LidarParams
from mapexplore.slam.grid import GridParams, OccupancyGrids


class PoseMapper:
    """Occupancy mapping on poses taken from one source, without localisation.

    Args:
        plan: The floor plan (its grid and free mask).
        n: Number of robots.
        lidar: Lidar geometry (beam angles and max range).
        grid: Inverse sensor model.
        pose_source: ``"true"`` for the ground-truth pose, ``"odometry"`` for dead reckoning.
    """

    pose_source = "true"

    def __init__(
        self,
        plan: FloorPlan,
        n: int,
        lidar: LidarParams | None = None,
        grid: GridParams | None = None,
    ) -> None:
        self.lidar = lidar or LidarParams()
        self.grids = OccupancyGrids(plan.grid, n, plan.free_mask, grid)
        self.angles = self.lidar.angles
        self.pose = np.zeros((n, 3))
        self._all = np.arange(n)
        self._ones = np.ones(n)

    @property
    def n(self) -> int:
        return self.grids.n

    def use_plans(self, plans: list[FloorPlan], idx: np.ndarray | None = None) -> None:
        """Robot ``idx[j]`` maps ``plans[j]`` from its next reset (a plan per robot); all
        robots, in order, without ``idx``."""
        if len(self.grids.free_totals) < self.n:
            self.grids.own_masks(self._all)
        for i, plan in zip(self._all if idx is None else idx, plans, strict=True):
            self.grids.set_free_mask(int(i), plan.free_mask)

    def _pick(self, odom_poses: np.ndarray, true_poses: np.ndarray) -> np.ndarray:
        return true_poses if self.pose_source == "true" else odom_poses

    def reset(
        self, idx: np.ndarray, scans: np.ndarray, odom_poses: np.ndarray, true_poses: np.ndarray
    ) -> None:
        """Forget the maps of robots ``idx`` and integrate their first scan (rows of ``idx``)."""
        self.grids.clear(idx)
        poses = self._pick(odom_poses, true_poses)
        self.pose[idx] = poses
        self.grids.integrate(idx, poses, scans, self.angles, self.lidar.max_range)

    def update(self, scans: np.ndarray, odom_poses: np.ndarray, true_poses: np.ndarray) -> None:
        """Integrate one scan per robot."""
        poses = self._pick(odom_poses, true_poses)
        self.pose[:] = poses
        self.grids.integrate(self._all, poses, scans, self.angles, self.lidar.max_range)

    def completeness(self) -> np.ndarray:
        return self.grids.completeness()

    def entropy(self) -> np.ndarray:
        return self.grids.entropy()

    def ternary(self, i: int) -> np.ndarray:
        return self.grids.ternary(i)

    def n_eff(self) -> np.ndarray:
        return self._ones


class GroundTruthMapper(PoseMapper):
    """Maps on the true pose: no localisation error (the fast default for training)."""

    pose_source = "true"


class OdometryMapper(PoseMapper):
    """Maps on dead-reckoned odometry poses: what mapping without SLAM looks like."""

    pose_source = "odometry"
