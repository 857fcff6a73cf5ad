"""``mode=rollout``: drive the scripted wall-avoiding explorer through one plan and write its
map, trajectory and GIF — the whole pipeline (plan → physics → lidar → mapping → files)
in seconds, no learning."""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from mapexplore.errors import ConfigError
from mapexplore.jobs.evaluate import job_identity
from mapexplore.jobs.report import final_report
from mapexplore.run.recorder import RunDir


def rollout(cfg: DictConfig, out_dir: Path) -> dict:
    """Run the rollout job of ``cfg`` into ``out_dir``; return its summary."""
    from mapexplore.envs.factory import make_env, make_sim_params
    from mapexplore.rollout import WallAvoider, run_rollout

    if cfg.env.num_envs not in (None, 1):
        raise ConfigError("the rollout job drives one robot: set env.num_envs=null")
    run = RunDir(out_dir)
    claim = run.claim("rollout", job_identity(cfg), bool(cfg.resume))
    if claim.status == "finished":
        return claim.summary
    env = make_env(cfg, seed=int(cfg.seed), emit_map=True)
    env.set_seed(int(cfg.seed))
    robot = make_sim_params(OmegaConf.to_container(cfg.env, resolve=True)).robot
    policy = WallAvoider(robot.max_linear, robot.max_angular, seed=int(cfg.seed))
    r = cfg.rollout
    summary = run_rollout(
        env, policy, int(r.steps), run,
        gif=bool(r.gif), frame_every=int(r.frame_every), scale=float(r.scale),
    )  # fmt: skip
    final_report({**summary, "algo": "wall-avoider"}, run.path)
    return summary
