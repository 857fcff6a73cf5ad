"""Training: ``train(cfg, out_dir) -> metrics`` (``python -m mapexplore mode=train``).

Collector → replay buffer → DDPG updates, with a progress bar, one ``episodes.csv`` row per
finished episode, noise-free evaluations of the EMA policy every ``budget.eval_every`` frames
and at the end (thesis §5.1: 11 episodes from the training start), ``summary.json`` and the
checkpoints ``latest.pt`` and ``best.pt`` (best mean evaluation completeness).
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

log = logging.getLogger(__name__)


class TrainingError(RuntimeError):
    """Training cannot go on (for example a non-finite loss); the message says why."""


KEEP = (
    "observation",
    "action",
    ("next", "observation"),
    ("next", "reward"),
    ("next", "done"),
    ("next", "terminated"),
    "steps_to_next_obs",  # n-step returns (algo.n_steps > 1)
)


def pick_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        from mapexplore.envs.factory import ConfigError

        raise ConfigError("device=cuda but no CUDA device is available; use device=auto or cpu")
    return torch.device(name)


def make_logger(cfg: DictConfig, out_dir: Path):
    """The TorchRL logger of ``conf/logger/*.yaml`` (``None`` for ``logger=none``), writing
    into the run directory unless the config names another."""
    from hydra.utils import instantiate

    spec = OmegaConf.to_container(cfg.logger, resolve=True)
    if spec.get("_target_") is None:
        return None
    for key in ("log_dir", "save_dir"):
        if key in spec and spec[key] is None:
            spec[key] = str(out_dir)
    return instantiate(spec)


def log_scalars(logger, values: dict[str, float], step: int) -> None:
    if logger is None:
        return
    for key, value in values.items():
        if value is not None and np.isfinite(value):
            logger.log_scalar(key, float(value), step=step)


def check_checkpoint(state: dict, algo: str, obs_dim: int, path: Path) -> None:
    """Refuse a checkpoint of another algorithm or observation layout, with a message."""
    if state.get("algo") != algo:
        raise TrainingError(
            f"{path} is a {state.get('algo')!r} checkpoint; this run's algorithm is {algo!r}"
        )
    if state.get("obs_dim") != obs_dim:
        raise TrainingError(
            f"{path} was saved with a {state.get('obs_dim')}-dimensional observation; this "
            f"run's is {obs_dim}-dimensional (features.parts / lidar_beams differ)"
        )


def stop_after_successes(budget: DictConfig) -> int | None:
    """``budget.stop_after_successes``: stop training once that many training episodes in a
    row have reached C, as the thesis stopped its runs at convergence (10); ``None`` trains
    the whole budget. Not in the budget files (a run's config without the key is the same
    training as before), so it is added: ``+budget.stop_after_successes=10``."""
    from mapexplore.envs.factory import ConfigError

    value = budget.get("stop_after_successes")
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ConfigError(
            f"budget.stop_after_successes must be a positive number of episodes, got {value!r}"
        )
    return value


def train(cfg: DictConfig, out_dir: Path) -> dict:
    """Train the configured agent; return the summary written to ``summary.json``."""
    from torchrl.collectors import Collector
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
    from torchrl.data.postprocs import MultiStep
    from torchrl.envs import InitTracker

    from mapexplore.agents import AGENTS
    from mapexplore.envs.factory import ConfigError, build_dataclass, make_env
    from mapexplore.evaluation import (
        AgentPolicy,
        eval_plans,
        evaluate,
        evaluate_on,
        finish_evaluation,
        make_writer,
    )

    out_dir.mkdir(parents=True, exist_ok=True)
    if bool(cfg.get("resume", False)) and (out_dir / "summary.json").is_file():
        log.info("%s already finished; nothing to resume", out_dir)
        return json.loads((out_dir / "summary.json").read_text())
    if cfg.algo.get("name") == "frontier":  # nothing to learn: the train-then-evaluate job
        return _frontier_job(cfg, out_dir)
    if cfg.get("reuse_training"):
        root = Path(str(cfg.reuse_training)).expanduser()
        if not root.is_dir():
            raise ConfigError(f"reuse_training={root}: no such directory")
        source = find_reusable_run(cfg, root, exclude=out_dir)
        if source is not None:
            return _reused_job(cfg, out_dir, source)
        log.warning(
            "reuse_training=%s: no finished run there was trained with this job's config; "
            "training it",
            root,
        )
    seed, budget = int(cfg.seed), cfg.budget
    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)  # noqa: NPY002 - only libraries that use the global state
    device = pick_device(str(cfg.device))
    algo = OmegaConf.to_container(cfg.algo, resolve=True)
    name = algo.pop("name", None)
    if name not in AGENTS:
        raise ConfigError(f"algo.name: unknown agent {name!r}; known agents: {', '.join(AGENTS)}")
    agent_cls, params_cls = AGENTS[name]
    params = build_dataclass(params_cls, algo, "algo")

    env = make_env(cfg, seed=seed, num_envs=int(cfg.train.num_envs))
    env = agent_cls.prepare_env(env, params)
    env.append_transform(InitTracker())
    single = OmegaConf.merge(cfg, {"env": {"num_envs": None}})
    eval_env = agent_cls.prepare_env(make_env(single, seed=seed + 10_000, emit_map=True), params)
    eval_env.append_transform(InitTracker())  # recurrent policies read is_init
    plan = env.base_env.plan
    writer = make_writer(env, out_dir, seed)

    obs_dim = env.observation_spec["observation"].shape[-1]
    agent = agent_cls(obs_dim, env.action_spec, params, device)
    agent.eval_policy.eval()
    # recurrent agents also need their state, reset flags and trajectory ids in the buffer
    agent_keys = (
        "is_init",
        ("next", "is_init"),
        "recurrent_state_h",
        "recurrent_state_c",
        ("next", "recurrent_state_h"),
        ("next", "recurrent_state_c"),
        ("collector", "traj_ids"),
        ("next", "truncated"),
        "step_count",
    )
    frames = int(budget.frames)
    stop_after = stop_after_successes(budget)
    size = min(params.buffer_size, frames)
    if hasattr(agent, "make_buffer"):  # sequence replay for recurrent agents
        buffer = agent.make_buffer(size, device)
    else:
        buffer = TensorDictReplayBuffer(
            storage=LazyTensorStorage(size, device=device), batch_size=params.batch_size
        )
    # n-step returns: TorchRL's MultiStep sums n discounted rewards per transition and the
    # value estimator discounts the bootstrap by gamma ** steps_to_next_obs
    n_steps = int(getattr(params, "n_steps", 1))
    multistep = MultiStep(params.gamma, n_steps) if n_steps > 1 else None
    logger = make_logger(cfg, out_dir)
    done_frames, losses, recent, saved_at, converged = 0, {}, [], -1, False
    trained_s = 0.0  # training time before a resume (checkpoints carry it on)
    next_eval, best = int(budget.eval_every), -1.0

    def save(path_name: str, full: bool = False) -> None:
        """Write a checkpoint atomically; ``full`` adds what resuming needs."""
        nonlocal saved_at
        state = {
            "algo": name,
            "obs_dim": obs_dim,
            "frames": done_frames,
            "agent": agent.state_dict(),
            "config": OmegaConf.to_container(cfg, resolve=True),
        }
        if full:
            buffer.dumps(out_dir / "replay")
            state.update(
                episodes=dict(writer.count),
                best=best,
                next_eval=next_eval,
                recent=recent,
                converged=converged,
                torch_rng=torch.get_rng_state(),
                resume_seed=seed + done_frames,
                train_time_s=trained_s + time.time() - t0,
            )
            saved_at = done_frames
        tmp = out_dir / f".{path_name}.tmp"
        torch.save(state, tmp)
        tmp.replace(out_dir / path_name)

    ckpt = out_dir / "latest.pt"
    if bool(cfg.get("resume", False)) and ckpt.is_file():
        state = torch.load(ckpt, weights_only=False)
        check_checkpoint(state, name, obs_dim, ckpt)
        if "episodes" not in state:
            raise TrainingError(f"{ckpt} holds weights only; it cannot resume a run")
        agent.load_state_dict(state["agent"])
        buffer.loads(out_dir / "replay")
        done_frames, best, next_eval = state["frames"], state["best"], state["next_eval"]
        recent, converged = state.get("recent", []), bool(state.get("converged", False))
        trained_s = float(state.get("train_time_s", 0.0))
        _keep_records(writer, state["episodes"])
        torch.set_rng_state(state["torch_rng"])
        env.set_seed(int(state["resume_seed"]))
        log.info(
            "resumed %s at frame %d (%d train episodes)", ckpt, done_frames, writer.count["train"]
        )
    collector = None
    if done_frames < frames and not converged:  # a resumed run whose training ended: tests
        collector = Collector(
            env,
            agent.explore,
            frames_per_batch=int(budget.frames_per_batch),
            total_frames=frames - done_frames,
            init_random_frames=max(int(budget.init_random_frames) - done_frames, 0),
            device=device,
        )

    t0 = time.time()
    bar = tqdm(total=frames, initial=done_frames, desc="train", unit="frame", dynamic_ncols=True)
    for data in collector or ():
        n = data.numel()
        done_frames += n
        stored = multistep(data) if multistep is not None else data
        buffer.extend(stored.reshape(-1).select(*KEEP, *agent_keys, strict=False))
        agent.noise_step(n)
        recent += writer.write_finished(data, "train", done_frames)
        recent = recent[-max(20, stop_after or 0) :]
        converged = stop_after is not None and (
            len(recent) >= stop_after and all(r["success"] for r in recent[-stop_after:])
        )
        if converged:  # the policy that converged is the one tested: no update after it
            bar.update(n)
            log.info(
                "the last %d training episodes all reached C: stopped at frame %d "
                "(budget.stop_after_successes)",
                stop_after,
                done_frames,
            )
            break
        if done_frames >= int(budget.init_random_frames) and len(buffer) >= params.batch_size:
            for _ in range(int(budget.updates_per_batch)):
                try:
                    losses = agent.update(buffer.sample().to(device))
                except FloatingPointError as exc:
                    save("latest.pt")
                    writer.close()
                    raise TrainingError(
                        f"{exc} at frame {done_frames}; stopped. The weights before this "
                        f"update are in {out_dir / 'latest.pt'}"
                    ) from exc
        if done_frames >= next_eval:  # periodic noise-free evaluation, best checkpoint
            next_eval += int(budget.eval_every)
            rows = evaluate(
                agent.eval_policy,
                eval_env,
                int(budget.eval_episodes_periodic),
                writer,
                done_frames,
                eval_set="periodic",
            )
            score = float(np.mean([r["map_completeness"] for r in rows])) if rows else -1.0
            log_scalars(
                logger,
                {
                    "eval/map_completeness": score,
                    "eval/success_rate": np.mean([r["success"] for r in rows]),
                },
                done_frames,
            )
            if score > best:
                best = score
                save("best.pt")
            save("latest.pt", full=True)
        bar.update(n)
        log_scalars(
            logger,
            {
                "train/map_completeness": np.mean([r["map_completeness"] for r in recent])
                if recent
                else None,
                "train/success_rate": np.mean([r["success"] for r in recent]) if recent else None,
                **{f"loss/{k.removeprefix('loss_')}": v for k, v in losses.items()},
                "time/frames_per_s": done_frames / max(time.time() - t0, 1e-9),
            },
            done_frames,
        )
        if recent:
            bar.set_postfix(
                completeness=f"{np.mean([r['map_completeness'] for r in recent]):.1%}",
                success=f"{np.mean([r['success'] for r in recent]):.0%}",
                refresh=False,
            )
    bar.close()
    if collector is not None:
        collector.shutdown()
    train_time = trained_s + time.time() - t0
    if saved_at != done_frames:  # the end of training: a run killed from here on is re-tested
        save("latest.pt", full=True)
    # the final test starts the eval env's stream afresh, so a resumed run tests the same way
    eval_env.set_seed(seed + 10_000)

    gif = str((cfg.get("eval") or {}).get("gif", "best"))
    eval_rows = evaluate(
        agent.eval_policy,
        eval_env,
        int(budget.eval_episodes),
        writer,
        done_frames,
        out_dir,
        gif=gif,
    )
    final = float(np.mean([r["map_completeness"] for r in eval_rows])) if eval_rows else -1.0
    if final > best:
        save("best.pt")
    source = AgentPolicy(agent_cls, params, agent, obs_dim, out_dir / "latest.pt")
    transfer = []
    for other in eval_plans(cfg):  # transfer: the same policy on other plans and starts
        transfer += evaluate_on(cfg, source, writer, done_frames, out_dir, plan=other)
    writer.close()
    if transfer:
        finish_evaluation(transfer, {"algo": name}, out_dir)
    summary = {
        "algo": name,
        "floorplan": plan.name,
        "frames": done_frames,
        "stopped_at_convergence": converged,
        "train_episodes": writer.count["train"],
        "train_time_s": round(train_time, 2),
        "eval_episodes": len(eval_rows),
        "eval_map_completeness": float(np.mean([r["map_completeness"] for r in eval_rows]))
        if eval_rows
        else None,
        "eval_success_rate": float(np.mean([r["success"] for r in eval_rows]))
        if eval_rows
        else None,
        "final_losses": losses,
        "transfer": _per_plan(transfer),
    }
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    log_scalars(
        logger,
        {
            "eval/final_map_completeness": summary["eval_map_completeness"],
            "eval/final_success_rate": summary["eval_success_rate"],
        },
        done_frames,
    )
    if (
        logger is not None
        and hasattr(logger, "experiment")
        and hasattr(logger.experiment, "finish")
    ):
        logger.experiment.finish()
    log.info(
        "trained %d frames in %.0f s; eval completeness %s",
        done_frames,
        train_time,
        summary["eval_map_completeness"],
    )
    return summary


#: Top-level config keys that do not change what a run learns; ``reuse_training`` compares
#: every other key (env, reward, algo, budget, seed, features, ...).
NOT_TRAINING = (
    "mode",
    "study",
    "dry_run",
    "threads",
    "checkpoint",
    "resume",
    "reuse_training",
    "device",
    "eval",
    "logger",
    "rollout",
)


def training_config(cfg: DictConfig | dict) -> dict:
    """The part of a (resolved) config that decides what a run learns."""
    data = cfg if isinstance(cfg, dict) else OmegaConf.to_container(cfg, resolve=True)
    return {k: v for k, v in data.items() if k not in NOT_TRAINING}


def find_reusable_run(cfg: DictConfig, root: Path, exclude: Path | None = None) -> Path | None:
    """A finished training run under ``root`` (its ``summary.json`` and ``latest.pt`` exist)
    whose checkpoint was trained with ``cfg``'s training config, or ``None``."""
    want = training_config(cfg)
    skip = Path(exclude).resolve() if exclude is not None else None
    for ckpt in sorted(Path(root).rglob("latest.pt")):
        run = ckpt.parent
        if run.resolve() == skip or not (run / "summary.json").is_file():
            continue
        try:
            state = torch.load(ckpt, weights_only=False, map_location="cpu")
        except Exception:  # not one of our checkpoints: not a candidate
            continue
        if isinstance(state, dict) and training_config(state.get("config") or {}) == want:
            return run
    return None


#: What a reused run's directory keeps of its source (the training's outputs, not its
#: Hydra files, logs, status, summary or replay buffer).
REUSED_FILES = ("episodes.csv", "latest.pt", "best.pt", "eval_trajectories.csv", "best_eval")


def _reused_job(cfg: DictConfig, out_dir: Path, source: Path) -> dict:
    """``reuse_training``: take ``source``'s training (checkpoints, final test, its episode
    rows but its transfer ones) as this job's and evaluate only ``eval.plans``; the rows
    are those the job would have written had it trained itself (same seed, same policy)."""
    import csv
    import shutil

    from mapexplore.envs.factory import make_env
    from mapexplore.evaluation import (
        eval_plans,
        evaluate_on,
        finish_evaluation,
        load_policy,
        make_writer,
    )

    log.info("reusing the training of %s (same training config)", source)
    for path in sorted(source.iterdir()):
        if path.is_file() and path.name.startswith(REUSED_FILES):
            shutil.copy2(path, out_dir / path.name)
    with open(out_dir / "episodes.csv", newline="") as f:  # transfer rows come last
        kept = [r for r in csv.DictReader(f) if r.get("eval_set") != "transfer"]
    summary = json.loads((source / "summary.json").read_text())
    policy, info, frames = load_policy(
        OmegaConf.merge(cfg, {"checkpoint": str(out_dir / "latest.pt")})
    )
    probe = make_env(OmegaConf.merge(cfg, {"env": {"num_envs": None}}), seed=0)
    writer = make_writer(probe, out_dir, int(cfg.seed))
    _keep_records(writer, {phase: sum(r["phase"] == phase for r in kept) for phase in writer.count})
    transfer = []
    for other in eval_plans(cfg):
        transfer += evaluate_on(cfg, policy, writer, frames, out_dir, plan=other)
    writer.close()
    if transfer:
        finish_evaluation(transfer, {"algo": info["algo"]}, out_dir)
    summary.update(transfer=_per_plan(transfer), reused_training=str(source))
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def _keep_records(writer, counts: dict[str, int]) -> None:
    """Keep the first ``counts[phase]`` episode rows of each phase and the poses of the kept
    evaluation episodes in ``eval_trajectories.csv`` (a resumed or reused run writes the
    tests after that point again, so neither rows nor poses are doubled)."""
    writer.truncate(counts)
    path = writer.path.parent / "eval_trajectories.csv"
    if not path.is_file():
        return
    lines = path.read_text().splitlines(keepends=True)
    episodes = writer.count["eval"]
    kept = lines[:1] + [line for line in lines[1:] if int(line.split(",")[2]) < episodes]
    path.write_text("".join(kept))


def _per_plan(rows: list[dict]) -> dict:
    """``{plan: {episodes, map_completeness, success_rate}}`` of evaluation rows."""
    out = {}
    for plan in dict.fromkeys(r["floorplan"] for r in rows):
        mine = [r for r in rows if r["floorplan"] == plan]
        out[plan] = {
            "episodes": len(mine),
            "map_completeness": float(np.mean([r["map_completeness"] for r in mine])),
            "success_rate": float(np.mean([r["success"] for r in mine])),
        }
    return out


def _frontier_job(cfg: DictConfig, out_dir: Path) -> dict:
    """``algo=frontier`` in a training job: the thesis's final evaluation (training start,
    ``budget.eval_episodes``) plus any ``eval.plans``, so sweeps can mix it with agents."""
    from mapexplore.evaluation import (
        FrontierPolicy,
        eval_plans,
        evaluate_on,
        finish_evaluation,
        make_writer,
    )

    source = FrontierPolicy()
    plan_name = str(cfg.env.floorplan)
    thesis = OmegaConf.merge(cfg, {"eval": {"starts": None, "repeats": None}})
    env, _ = source.make(OmegaConf.merge(cfg, {"env": {"num_envs": None}}), 0)
    plan = env.base_env.plan
    writer = make_writer(env, out_dir, int(cfg.seed))
    rows = evaluate_on(thesis, source, writer, 0, out_dir, plan=plan_name, eval_set="final")
    transfer = []
    for other in eval_plans(cfg):
        transfer += evaluate_on(cfg, source, writer, 0, out_dir, plan=other)
    writer.close()
    if transfer:
        finish_evaluation(transfer, {"algo": "frontier"}, out_dir)
    summary = {
        "algo": "frontier",
        "floorplan": plan.name,
        "frames": 0,
        "train_episodes": 0,
        "train_time_s": 0.0,
        "eval_episodes": len(rows),
        "eval_map_completeness": float(np.mean([r["map_completeness"] for r in rows])),
        "eval_success_rate": float(np.mean([r["success"] for r in rows])),
        "transfer": _per_plan(transfer),
    }
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    log.info("frontier on %s: eval completeness %.3f", plan.name, summary["eval_map_completeness"])
    return summary
