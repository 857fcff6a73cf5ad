"""``python -m mapexplore``: the Hydra app."""

from __future__ import annotations

import logging
import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from mapexplore.envs.factory import ConfigError

log = logging.getLogger("mapexplore")


def run(cfg: DictConfig, out_dir: Path) -> dict:
    """Run the configured job into ``out_dir`` and return its summary (callable from tests)."""
    from mapexplore.envs.factory import make_env, make_sim_params
    from mapexplore.rollout import WallAvoider, run_rollout

    if cfg.env.get("num_envs") not in (None, 1):
        raise ConfigError("the rollout job drives one robot: set env.num_envs=null")
    env = make_env(cfg, seed=int(cfg.seed), emit_map=True)
    env.set_seed(int(cfg.seed))
    robot = make_sim_params(OmegaConf.to_container(cfg.env, resolve=True)).robot
    policy = WallAvoider(robot.max_linear, robot.max_angular, seed=int(cfg.seed))
    r = cfg.rollout
    return run_rollout(
        env,
        policy,
        int(r.steps),
        out_dir,
        gif=bool(r.gif),
        frame_every=int(r.frame_every),
        scale=float(r.scale),
    )


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def _app(cfg: DictConfig) -> None:
    from hydra.core.hydra_config import HydraConfig

    from mapexplore.floorplan.model import FloorPlanError
    from mapexplore.train import TrainingError

    out_dir = Path(HydraConfig.get().runtime.output_dir)
    try:
        if cfg.mode == "train":
            from mapexplore.train import train

            train(cfg, out_dir)
        elif cfg.mode == "eval":
            from mapexplore.evaluation import evaluate_run

            evaluate_run(cfg, out_dir)
        elif cfg.mode == "rollout":
            run(cfg, out_dir)
        else:
            raise ConfigError(f"mode must be rollout, train or eval, got {cfg.mode!r}")
    except (ConfigError, FloorPlanError, TrainingError) as exc:
        log.error("%s", exc)
        sys.exit(2)


def main() -> None:
    _app()


if __name__ == "__main__":
    main()
