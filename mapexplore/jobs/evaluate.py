"""``mode=eval``: test a checkpoint or the frontier explorer on ``env.floorplan`` (or every
plan of ``eval.plans``) from ``eval.starts``; write the rows, the per-start table and the
summary."""

from __future__ import annotations

import logging
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from mapexplore.evaluation import eval_plans, evaluate_on, evaluation_summary
from mapexplore.jobs.report import final_report
from mapexplore.run.identity import flatten
from mapexplore.run.recorder import RunDir

log = logging.getLogger("mapexplore.eval")

#: Keys that change how a run is reported or run, not what an evaluation measures.
NOT_MEASURED = ("resume", "threads", "dry_run", "device", "logger", "study", "reuse_training")


def job_identity(cfg: DictConfig) -> dict:
    """What an evaluation or rollout measures: every key but :data:`NOT_MEASURED`."""
    data = OmegaConf.to_container(cfg, resolve=True)
    return flatten({k: v for k, v in data.items() if k not in NOT_MEASURED})


def evaluate_run(cfg: DictConfig, out_dir: Path, asked_algo: str | None = None) -> dict:
    """``mode=eval`` into ``out_dir``; returns the summary (``summary.json``)."""
    from mapexplore.envs.factory import make_env
    from mapexplore.policies import load_source, with_checkpoint_features

    cfg = with_checkpoint_features(cfg)
    source, info, frames = load_source(cfg, asked_algo)
    run = RunDir(out_dir)
    claim = run.claim("eval", job_identity(cfg), bool(cfg.resume))
    if claim.status == "finished":
        log.info("%s already finished; nothing to do", out_dir)
        return claim.summary
    if "checkpoint" in info:
        log.info("evaluating the %s agent of %s", info["algo"], info["checkpoint"])
    probe = make_env(OmegaConf.merge(cfg, {"env": {"num_envs": None}}), seed=0)
    writer = run.episodes_for(probe, int(cfg.seed))
    rows = []
    for name in eval_plans(cfg) or [None]:  # None: env.floorplan
        result = evaluate_on(cfg, source, plan=name, eval_set="final")
        rows += run.record_evaluation(result, writer, frames, str(cfg.eval.gif))
    writer.close()
    run.write_eval_table(rows, info["algo"])
    summary = evaluation_summary(rows, info)
    run.write_summary(summary)
    final_report(summary, run.path)
    return summary
