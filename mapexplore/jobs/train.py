"""``mode=train``: train the configured agent, test it, return the summary.

A training job is one of three: a :class:`~mapexplore.run.training.TrainingRun`; for
a scripted explorer (nothing to learn) the thesis's final test and any ``eval.plans``; or, with
``reuse_training``, the training of a finished run with the same training identity and only
``eval.plans`` tested.
"""

from __future__ import annotations

import csv
import logging
import shutil
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from mapexplore.errors import CheckpointError, ConfigError
from mapexplore.evaluation import eval_plans, evaluate_on, per_plan
from mapexplore.jobs.report import final_report
from mapexplore.policies import SCRIPTED
from mapexplore.run.identity import describe_difference, differing_keys, training_identity
from mapexplore.run.recorder import RunDir

log = logging.getLogger("mapexplore.train")

#: What a reused run's directory keeps of its source (the training's outputs, not its
#: Hydra files, logs, status, summary or replay buffer).
REUSED_FILES = ("episodes.csv", "latest.pt", "best.pt", "eval_trajectories.csv", "best_eval")


def train(cfg: DictConfig, out_dir: Path) -> dict:
    """Train the configured agent into ``out_dir``; return the summary (``summary.json``)."""
    from mapexplore.run.training import TrainingRun

    run = RunDir(out_dir)
    claim = run.claim("train", training_identity(cfg), bool(cfg.resume))
    if claim.status == "finished":
        log.info("%s already finished; nothing to resume", out_dir)
        return claim.summary
    if cfg.algo.name in SCRIPTED:
        summary = scripted_job(cfg, run)
    elif (source := _reusable(cfg, out_dir)) is not None:
        summary = reused_job(cfg, run, source)
    else:
        summary = TrainingRun(cfg, run, claim).execute()
    final_report(summary, run.path)
    return summary


def _reusable(cfg: DictConfig, out_dir: Path) -> Path | None:
    if not cfg.reuse_training:
        return None
    root = Path(str(cfg.reuse_training)).expanduser()
    if not root.is_dir():
        raise ConfigError(f"reuse_training={root}: no such directory")
    source, nearest = find_reusable_run(cfg, root, exclude=out_dir)
    if source is None:
        why = f" (the nearest differs in {nearest})" if nearest else ""
        log.warning(
            "reuse_training=%s: no finished run there was trained with this job's training "
            "config%s; training it",
            root,
            why,
        )
    return source


def find_reusable_run(
    cfg: DictConfig, root: Path, exclude: Path | None = None
) -> tuple[Path | None, str]:
    """A finished run under ``root`` (``summary.json`` and ``latest.pt``) with ``cfg``'s
    training identity, or ``None`` and how the nearest such run differs."""
    want = training_identity(cfg)
    skip = Path(exclude).resolve() if exclude is not None else None
    nearest, fewest = "", None
    for ckpt in sorted(Path(root).rglob("latest.pt")):
        run = ckpt.parent
        if run.resolve() == skip or not (run / "summary.json").is_file():
            continue
        try:
            config = RunDir(run).load_checkpoint(ckpt).get("config") or {}
        except CheckpointError:  # not one of our checkpoints: not a candidate
            continue
        theirs = training_identity(config)
        if theirs == want:
            return run, ""
        keys = differing_keys(want, theirs)
        if fewest is None or len(keys) < fewest:
            fewest, nearest = len(keys), f"{run}: {describe_difference(want, theirs)}"
    return None, nearest


def reused_job(cfg: DictConfig, run: RunDir, source: Path) -> dict:
    """Take ``source``'s training (checkpoints, final test, its episode rows but its
    transfer ones) as this job's and test only ``eval.plans``; the rows are those the job
    would have written had it trained itself (same seed, same policy)."""
    import json

    from mapexplore.envs.factory import make_env
    from mapexplore.policies import load_source

    log.info("reusing the training of %s (same training config)", source)
    for path in sorted(source.iterdir()):
        if path.is_file() and path.name.startswith(REUSED_FILES):
            shutil.copy2(path, run.path / path.name)
    with open(run.path / "episodes.csv", newline="") as f:  # transfer rows come last
        kept = [r for r in csv.DictReader(f) if r.get("eval_set") != "transfer"]
    summary = json.loads((source / "summary.json").read_text())
    policy, info, frames = load_source(
        OmegaConf.merge(cfg, {"checkpoint": str(run.path / "latest.pt")})
    )
    probe = make_env(OmegaConf.merge(cfg, {"env": {"num_envs": None}}), seed=0)
    writer = run.episodes_for(probe, int(cfg.seed))
    run.roll_back(writer, {ph: sum(r["phase"] == ph for r in kept) for ph in writer.count}, frames)
    transfer = test_plans(cfg, policy, run, writer, frames, info["algo"])
    summary.update(transfer=per_plan(transfer), reused_training=str(source))
    run.write_summary(summary)
    return summary


def test_plans(cfg: DictConfig, source, run: RunDir, writer, frames: int, algo: str) -> list:
    """Test ``source`` on every plan of ``eval.plans``; write and return the rows."""
    rows = []
    for plan in eval_plans(cfg):
        result = evaluate_on(cfg, source, plan=plan)
        rows += run.record_evaluation(result, writer, frames, str(cfg.eval.gif))
    writer.close()
    if rows:
        run.write_eval_table(rows, algo)
    return rows


def scripted_job(cfg: DictConfig, run: RunDir) -> dict:
    """An explorer trained by no run (``algo=frontier``, ``nearest_frontier``,
    ``wall_follower``, ``completion_tour``) in a training job: nothing to learn, so the
    thesis's final test (training start, ``budget.eval_episodes``) plus any ``eval.plans``,
    and sweeps can mix it with agents."""
    from mapexplore.evaluation import mean_of
    from mapexplore.policies import SCRIPTED

    name = str(cfg.algo.name)
    source = SCRIPTED[name]()
    thesis = OmegaConf.merge(cfg, {"eval": {"starts": None, "repeats": None}})
    env, _ = source.make(OmegaConf.merge(cfg, {"env": {"num_envs": None}}), 0)
    writer = run.episodes_for(env, int(cfg.seed))
    final = evaluate_on(thesis, source, eval_set="final")  # on env.floorplan
    rows = run.record_evaluation(final, writer, 0, str(cfg.eval.gif))
    transfer = test_plans(cfg, source, run, writer, 0, name)
    summary = {
        "algo": name,
        "floorplan": env.base_env.source.name,
        "frames": 0,
        "train_episodes": 0,
        "train_time_s": 0.0,
        "eval_episodes": len(rows),
        "eval_map_completeness": mean_of(rows, "map_completeness"),
        "eval_success_rate": mean_of(rows, "success"),
        "transfer": per_plan(transfer),
    }
    run.write_summary(summary)
    return summary
