"""Wheel odometry with the standard odometry motion model (Thrun et al., *Probabilistic
Robotics*, §5.4): each control step's true motion is decomposed into a first rotation, a
translation and a second rotation, each corrupted by zero-mean Gaussian noise whose standard
deviation grows with the motion, and the noisy increments are integrated into the odometry
pose. With all four coefficients zero the odometry equals the true pose exactly.

The coefficients play the role of gmapping's ``srr``, ``srt``, ``str`` and ``stt``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np


@dataclass(frozen=True, slots=True)
class OdometryParams:
    """Noise coefficients of the odometry motion model.

    Args:
        rot_from_rot: rad of rotation noise per rad of rotation (α1).
        rot_from_trans: rad of rotation noise per metre of translation (α2).
        trans_from_trans: metres of translation noise per metre (α3).
        trans_from_rot: metres of translation noise per rad of rotation (α4).
    """

    rot_from_rot: float = 0.02
    rot_from_trans: float = 0.02
    trans_from_trans: float = 0.02
    trans_from_rot: float = 0.005

    def __post_init__(self) -> None:
        for key in ("rot_from_rot", "rot_from_trans", "trans_from_trans", "trans_from_rot"):
            if getattr(self, key) < 0:
                raise ValueError(f"odometry.{key} must be >= 0, got {getattr(self, key)}")

    @property
    def noiseless(self) -> bool:
        return not any(
            (self.rot_from_rot, self.rot_from_trans, self.trans_from_trans, self.trans_from_rot)
        )


@numba.njit(cache=True, nogil=True)
def _integrate(pose, last, true, noise, a1, a2, a3, a4):  # pragma: no cover - compiled
    """In place: move ``pose`` by the noisy (rot1, trans, rot2) taking ``last`` to ``true``."""
    two_pi = 2.0 * math.pi
    for i in range(pose.shape[0]):
        dx = true[i, 0] - last[i, 0]
        dy = true[i, 1] - last[i, 1]
        trans = math.hypot(dx, dy)
        heading = math.atan2(dy, dx) if trans > 1e-9 else last[i, 2]
        rot1 = (heading - last[i, 2] + math.pi) % two_pi - math.pi
        if abs(rot1) > math.pi / 2:  # reversing: a negative translation, small rot1
            trans = -trans
            rot1 = (rot1 - math.pi + math.pi) % two_pi - math.pi
        rot2 = (true[i, 2] - last[i, 2] - rot1 + math.pi) % two_pi - math.pi
        r1, r2, d = abs(rot1), abs(rot2), abs(trans)
        rot1 += noise[0, i] * (a1 * r1 + a2 * d)
        trans += noise[1, i] * (a3 * d + a4 * (r1 + r2))
        rot2 += noise[2, i] * (a1 * r2 + a2 * d)
        h = pose[i, 2] + rot1
        pose[i, 0] += trans * math.cos(h)
        pose[i, 1] += trans * math.sin(h)
        pose[i, 2] = (h + rot2 + math.pi) % two_pi - math.pi
        last[i, 0] = true[i, 0]
        last[i, 1] = true[i, 1]
        last[i, 2] = true[i, 2]


class Odometry:
    """Dead-reckoned poses for ``n`` robots, driven by their true motion.

    Args:
        n: Number of robots.
        params: Noise coefficients.
    """

    def __init__(self, n: int, params: OdometryParams | None = None) -> None:
        self.params = params or OdometryParams()
        self.pose = np.zeros((n, 3))
        self._last_true = np.zeros((n, 3))
        self._zeros = np.zeros((3, n))

    def reset(self, idx: np.ndarray, true_poses: np.ndarray) -> None:
        """Start robots ``idx`` at their true pose (odometry frame = world frame at reset)."""
        self.pose[idx] = true_poses
        self._last_true[idx] = true_poses

    def update(self, true_poses: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Integrate the motion since the last call; return the odometry poses ``(n, 3)``."""
        p = self.params
        noise = self._zeros if p.noiseless else rng.standard_normal(self._zeros.shape)
        _integrate(
            self.pose,
            self._last_true,
            np.ascontiguousarray(true_poses, dtype=np.float64),
            noise,
            p.rot_from_rot,
            p.rot_from_trans,
            p.trans_from_trans,
            p.trans_from_rot,
        )
        return self.pose.copy()
