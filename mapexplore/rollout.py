"""A scripted explorer and a rollout that records its map, trajectory and frames
(``mode=rollout``, :mod:`mapexplore.jobs.rollout`): the whole pipeline (plan → physics →
lidar → mapping → files) in seconds, without learning.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
import torch
from tqdm import tqdm

from mapexplore.envs.transforms import COMPLETENESS, SLAM_MAP

log = logging.getLogger(__name__)


@dataclass
class WallAvoider:
    """Reactive explorer: head for the longest free direction ahead, turn away when blocked.

    Args:
        max_linear: Forward speed setpoint in m/s.
        max_angular: Largest turn rate in rad/s.
        clearance: Turn on the spot when anything ahead is closer than this (m).
        seed: Seed of the small random heading bias that breaks symmetric dead-ends.
    """

    max_linear: float = 0.22
    max_angular: float = 2.84
    clearance: float = 0.45
    seed: int = 0

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng(self.seed)
        self._bias = 0.0

    def __call__(self, scan: np.ndarray) -> np.ndarray:
        n = len(scan)
        rel = (np.arange(n) * (2 * math.pi / n) + math.pi) % (2 * math.pi) - math.pi
        ahead = np.abs(rel) < math.radians(30)
        if self.rng.random() < 0.05:
            self._bias = float(self.rng.normal(0.0, 0.6))
        if scan[ahead].min() < self.clearance:
            side = (
                scan[(rel > 0) & (rel < math.pi / 2)].mean()
                - scan[(rel < 0) & (rel > -math.pi / 2)].mean()
            )
            return np.array([0.0, math.copysign(self.max_angular * 0.6, side)])
        window = np.abs(rel) < math.radians(70)
        best = rel[window][np.argmax(scan[window])] + self._bias
        w = float(np.clip(2.0 * best, -self.max_angular, self.max_angular))
        return np.array([self.max_linear, w])


@dataclass(frozen=True)
class WallFollowerParams:
    """``algo=wall_follower``: the :class:`WallAvoider` as a test entrant (a floor that any
    explorer should beat).

    Args:
        clearance: Turn on the spot when anything ahead is closer than this (m).
    """

    clearance: float = 0.45


class ScriptedPolicy:
    """A scan-to-setpoint explorer as a policy of a single-robot env's tensordict."""

    def __init__(self, explorer: WallAvoider) -> None:
        self.explorer = explorer

    def __call__(self, td):
        action = self.explorer(td.get("scan").numpy())
        td.set("action", torch.as_tensor(action, dtype=torch.float32))
        return td


def run_rollout(
    env,
    policy: WallAvoider,
    steps: int,
    run,
    *,
    gif: bool = True,
    frame_every: int = 2,
    scale: float = 40.0,
) -> dict:
    """Drive ``policy`` in a single-robot env from :func:`make_env` for ``steps`` control
    steps or until the episode ends (map completed, or the episode's step limit).

    ``run`` (a :class:`~mapexplore.run.recorder.RunDir`) writes ``map.png``,
    ``map.pgm``/``map.yaml`` (ROS map_server), ``trajectory.csv``, ``summary.json`` and,
    with ``gif``, ``episode.gif``; returns the summary.
    """
    from mapexplore.envs.episode import episode_values
    from mapexplore.envs.factory import reward_terms
    from mapexplore.render import render_frame, save_animation

    out_dir = run.path
    plan = env.base_env.plan
    td = env.reset()
    traj, frames, contacts = [td["true_pose"].numpy().copy()], [], 0
    bar = tqdm(range(steps), desc="rollout", unit="step", dynamic_ncols=True)
    for t in bar:
        action = policy(td["scan"].numpy())
        td.set("action", torch.as_tensor(action, dtype=torch.float32))
        td = env.step(td)["next"]
        traj.append(td["true_pose"].numpy().copy())
        contacts += int(td["contact"].item())
        c = float(td[COMPLETENESS].item())
        bar.set_postfix(completeness=f"{c:.1%}", contacts=contacts, refresh=False)
        if gif and t % frame_every == 0:
            frames.append(
                render_frame(
                    plan,
                    td[SLAM_MAP].numpy(),
                    traj[-1],
                    td["scan"].numpy(),
                    np.array(traj),
                    scale=scale,
                    text=f"t={t + 1}  c={c:.1%}",
                )
            )
    ternary = td[SLAM_MAP].numpy()
    run.save_ternary_map(ternary, plan, out_dir / "map")
    traj = np.array(traj)
    np.savetxt(out_dir / "trajectory.csv", traj, delimiter=",", header="x,y,yaw", comments="")
    if gif and frames:
        save_animation(frames, out_dir / "episode.gif", fps=10)
    length = float(np.hypot(*np.diff(traj[:, :2], axis=0).T).sum())
    episode = episode_values(td["episode"], reward_terms(env))
    summary = {
        "floorplan": plan.name,
        "start": env.base_env.start_names[0],
        "steps": int(episode["actions"]),
        "map_completeness": round(c, 4),
        "success": bool(episode["success"]),
        "reward": round(episode["reward"], 4),
        **{k: round(v, 4) for k, v in episode.items() if k.startswith("reward_")},
        "crash_steps": int(episode["crash_steps"]),
        "contact_steps": contacts,
        "trajectory_length_m": round(length, 3),
    }
    run.write_summary(summary)
    return summary
