"""A Gymnasium view of the same simulation, for users outside TorchRL.

    import gymnasium, mapexplore
    env = gymnasium.make("mapexplore/Explore-v0", floorplan="maze")

Observation: a dict of ``scan`` (lidar ranges), ``odom_pose`` and ``map_completeness``; the
map is built on the true pose. Reward: the oracle area gain ``c_t - c_{t-1}`` (thesis eq.
4.3), so the env is useful as it is; the episode terminates when completeness reaches
``completeness_threshold`` and is truncated by Gymnasium's ``TimeLimit`` (1000 steps).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from mapexplore.envs.explore import RobotBatch, SimParams
from mapexplore.floorplan.importers import load_floorplan
from mapexplore.slam.mappers import GroundTruthMapper


class ExploreGymEnv(gym.Env):
    """One robot exploring a floor plan.

    Args:
        floorplan: Built-in name or path of a plan.
        start: Start selection (a name, ``all``, ``uniform`` or ``random``).
        completeness_threshold: Terminate when the map is this complete (thesis: 0.93).
        render_mode: ``None`` or ``"rgb_array"``.
        sim: Physical parameters.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 5}

    def __init__(
        self,
        floorplan: str = "maze",
        start: str = "all",
        completeness_threshold: float = 0.93,
        render_mode: str | None = None,
        sim: SimParams | None = None,
    ) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.sim = sim or SimParams()
        self.plan = load_floorplan(floorplan, robot_radius=self.sim.robot.radius)
        self.start = start
        self.threshold = completeness_threshold
        self.render_mode = render_mode
        self._robots = RobotBatch(self.plan, 1, self.sim, start, seed=None)
        self._mapper = GroundTruthMapper(self.plan, 1, self.sim.lidar)
        lp, rp = self.sim.lidar, self.sim.robot
        self.observation_space = spaces.Dict(
            {
                "scan": spaces.Box(lp.min_range, lp.max_range, (lp.num_beams,), np.float32),
                "odom_pose": spaces.Box(-np.inf, np.inf, (3,), np.float32),
                "map_completeness": spaces.Box(0.0, 1.0, (1,), np.float32),
            }
        )
        self.action_space = spaces.Box(
            rp.action_low.astype(np.float32), rp.action_high.astype(np.float32), (2,), np.float32
        )
        self._last: tuple[np.ndarray, ...] | None = None
        self._trajectory: list[np.ndarray] = []
        self._completeness = 0.0

    def _obs(self, scan: np.ndarray, odom: np.ndarray) -> dict[str, np.ndarray]:
        return {
            "scan": scan[0].astype(np.float32),
            "odom_pose": odom[0].astype(np.float32),
            "map_completeness": np.array([self._completeness], dtype=np.float32),
        }

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None:
            self._robots.seed(seed)
        scan, odom, true = self._robots.reset(np.array([0]))
        self._mapper.reset(np.array([0]), scan, odom, true)
        self._completeness = float(self._mapper.completeness()[0])
        self._last = (scan, true)
        self._trajectory = [true[0].copy()]
        info = {"true_pose": true[0], "start": self._robots.start_names[0]}
        return self._obs(scan, odom), info

    def step(self, action: np.ndarray):
        if self._last is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(action, dtype=np.float64).reshape(1, 2)
        scan, odom, true, contact = self._robots.step(a)
        self._mapper.update(scan, odom, true)
        c = float(self._mapper.completeness()[0])
        reward = c - self._completeness
        self._completeness = c
        self._last = (scan, true)
        self._trajectory.append(true[0].copy())
        terminated = c >= self.threshold
        info = {"true_pose": true[0], "contact": bool(contact[0]), "map_completeness": c}
        return self._obs(scan, odom), float(reward), bool(terminated), False, info

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array" or self._last is None:
            return None
        from mapexplore.render import render_frame

        scan, true = self._last
        return render_frame(
            self.plan,
            self._mapper.ternary(0),
            true[0],
            scan[0],
            np.array(self._trajectory),
            robot_radius=self.sim.robot.radius,
        )
