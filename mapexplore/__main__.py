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


def _dispatch(cfg: DictConfig, out_dir: Path) -> dict:
    if cfg.mode == "train":
        from mapexplore.train import train

        return train(cfg, out_dir)
    if cfg.mode == "eval":
        from mapexplore.evaluation import evaluate_run

        return evaluate_run(cfg, out_dir)
    if cfg.mode == "rollout":
        return run(cfg, out_dir)
    raise ConfigError(f"mode must be rollout, train or eval, got {cfg.mode!r}")


def _set_threads(cfg: DictConfig, parallel_jobs: int) -> None:
    """``threads``, or the cores shared among the launcher's parallel jobs."""
    import os

    import torch

    cores = os.cpu_count() or 1
    if parallel_jobs <= 0:  # joblib's n_jobs=-1: one job per core
        parallel_jobs = cores
    threads = cfg.get("threads")
    if threads is None and parallel_jobs > 1:
        threads = max(1, cores // parallel_jobs)
    if threads is not None:
        torch.set_num_threads(int(threads))


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def _app(cfg: DictConfig) -> None:
    import traceback

    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    from mapexplore.floorplan.model import FloorPlanError
    from mapexplore.sweeps import read_status, write_status
    from mapexplore.train import TrainingError

    hc = HydraConfig.get()
    out_dir = Path(hc.runtime.output_dir)
    if hc.mode != RunMode.MULTIRUN:
        if bool(cfg.get("dry_run", False)):  # the composed job, as it would run; none run
            from omegaconf.errors import OmegaConfBaseException

            try:
                print(OmegaConf.to_yaml(cfg, resolve=True), end="")
            except OmegaConfBaseException as exc:
                log.error("the config does not resolve: %s", exc)
                sys.exit(2)
            log.info("dry run: nothing was run")
            return
        _set_threads(cfg, 1)
        try:
            _dispatch(cfg, out_dir)
        except (ConfigError, FloorPlanError, TrainingError) as exc:
            log.error("%s", exc)
            sys.exit(2)
        return
    # one job of a sweep: never stop the others; record the outcome for sweep_index.csv
    overrides = list(hc.overrides.task)
    if bool(cfg.get("dry_run", False)):
        write_status(out_dir, "dry_run", overrides=overrides)
        log.info("dry run: %s", " ".join(overrides))
        return
    if read_status(out_dir).get("status") == "completed":
        log.info("%s already completed; skipped", out_dir)
        return
    _set_threads(cfg, int(OmegaConf.select(hc, "launcher.n_jobs", default=1) or 1))
    write_status(out_dir, "running", overrides=overrides, error="")
    try:
        _dispatch(cfg, out_dir)
    except Exception as exc:  # any failure is this job's result, not the sweep's end
        known = isinstance(exc, (ConfigError, FloorPlanError, TrainingError))
        log.error("job failed: %s", exc if known else traceback.format_exc())
        write_status(out_dir, "failed", error=f"{type(exc).__name__}: {exc}")
        return
    write_status(out_dir, "completed")


def main() -> None:
    from mapexplore import sweeps

    _app()
    if sweeps.FAILED:
        sys.exit(1)


if __name__ == "__main__":
    main()
