"""Evaluation of any policy on any floor plan (``python -m mapexplore mode=eval``).

A policy is a trained agent's noise-free policy (``checkpoint=PATH``) or the frontier
explorer (``algo=frontier``). ``eval.starts`` picks where episodes begin — the run's own
start (``null``), every start of the plan (``all``), a name or a list of names, ``uniform``
(a start drawn uniformly, random yaw) or ``random`` (any free pose, random yaw) — and
``eval.repeats`` how many episodes from each. Every episode is an ``episodes.csv`` row
(phase ``eval``) with its ``end_reason``; trajectories go to ``eval_trajectories.csv``; the
best episode's SLAM map to ``best_eval_map.*``; GIFs per ``eval.gif`` (``none``, ``best``,
``all``); a per-start table is printed and written to ``eval_summary.csv``.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

log = logging.getLogger(__name__)

#: ``end_reason`` values: the map reached C; the step limit; the explorer found no
#: reachable frontier left (frontier explorer only).
END_REASONS = ("success", "truncated", "no_frontier")


def run_episode(env, policy, max_steps: int):
    """One episode of ``policy`` in a single-robot ``env``; returns ``(trajectory, reason)``.

    ``reason`` is ``None`` when the env ended the episode (success or truncation, read from
    the episode record) or ``"no_frontier"`` when a policy with a ``finished`` flag (the
    frontier explorer) gave up; its last step is then marked done so it gets a row.
    """
    if not hasattr(policy, "finished"):
        return env.rollout(max_steps + 1, policy, break_when_any_done=True), None
    if hasattr(policy, "reset"):
        policy.reset()
    td, steps = env.reset(), []
    for _ in range(max_steps + 1):
        policy(td)
        if policy.finished:
            if not steps:  # nothing reachable from the start: one standing step for the row
                td.set("action", torch.zeros_like(td.get("action")))
                steps.append(env.step(td).clone(False))
            break
        td = env.step(td)
        steps.append(td.clone(False))
        if td.get(("next", "done")).any():
            break
        td = env.step_mdp(td)
    traj = torch.stack(steps)
    if policy.finished and not traj.get(("next", "done"))[-1].any():
        traj.get(("next", "done"))[-1] = True
        return traj, "no_frontier"
    return traj, None


def evaluate(
    policy,
    env,
    episodes: int,
    writer,
    env_steps: int,
    out_dir: Path | None = None,
    gif: str = "best",
    tag: str = "",
    eval_set: str = "final",
) -> list[dict]:
    """Run ``episodes`` noise-free episodes of ``policy`` in ``env``; write and return rows.

    With ``out_dir`` also append every episode's true poses and map completeness to
    ``eval_trajectories.csv`` (columns ``floorplan, start, episode, t, x, y, yaw,
    map_completeness``) and save the best episode's
    (highest completeness, then shortest path) final SLAM map as
    ``best_eval_map<tag>.png`` plus ROS ``.pgm``/``.yaml``; ``gif`` is ``"best"`` (that
    episode's GIF), ``"all"`` (one per episode) or ``"none"``. ``env`` must then emit the
    map (``make_env(..., emit_map=True)``).
    """
    from torchrl.envs import StepCounter
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from mapexplore.envs.factory import find_transform

    rows, best, lines = [], None, []
    writer.eval_set = eval_set
    max_steps = int(find_transform(env, StepCounter).max_steps)
    if hasattr(policy, "eval"):
        policy.eval()
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(episodes):
            traj, reason = run_episode(env, policy, max_steps)
            new = writer.write_finished(traj, "eval", env_steps, end_reason=reason)
            rows += new
            if out_dir is None or not new:
                continue
            row = new[-1]
            poses = torch.cat([traj["true_pose"][:1], traj["next", "true_pose"]]).numpy()
            comp = torch.cat(
                [traj["map_completeness"][:1], traj["next", "map_completeness"]]
            ).reshape(-1)
            lines += [
                f"{row['floorplan']},{row['start']},{row['episode']},{t},"
                f"{x:.4f},{y:.4f},{a:.4f},{c:.5f}"
                for t, ((x, y, a), c) in enumerate(zip(poses, comp.tolist(), strict=True))
            ]
            if gif == "all":
                save_gif(env, row, traj, poses, out_dir / f"eval_{row['episode']:04d}.gif")
            key = (row["map_completeness"], -row["trajectory_length_m"])
            if best is None or key > best[0]:
                best = (key, row, traj, poses)
    if out_dir is not None and best is not None:
        path = out_dir / "eval_trajectories.csv"
        header = [] if path.exists() else ["floorplan,start,episode,t,x,y,yaw,map_completeness"]
        with open(path, "a") as f:
            f.write("\n".join(header + lines) + "\n")
        _, row, traj, poses = best
        save_map(env, traj, out_dir / f"best_eval_map{tag}")
        if gif == "best":
            save_gif(env, row, traj, poses, out_dir / f"best_eval{tag}.gif")
    return rows


def save_map(env, traj, stem: Path) -> None:
    """The episode's final SLAM map as ``<stem>.png`` and ROS ``<stem>.pgm``/``.yaml``."""
    from PIL import Image

    from mapexplore.render import map_rgb
    from mapexplore.slam.grid import save_ros_map

    final = traj["next", "slam_map"][-1].numpy()
    save_ros_map(final, env.base_env.plan.grid, stem)
    Image.fromarray(map_rgb(final)[::-1]).save(stem.with_suffix(".png"))


def save_gif(env, row: dict, traj, poses: np.ndarray, path: Path) -> None:
    """An animation of one episode (at most ~150 frames)."""
    from mapexplore.render import render_frame, save_animation

    plan = env.base_env.plan
    maps, scans = traj["next", "slam_map"].numpy(), traj["next", "scan"].numpy()
    every = max(1, len(maps) // 150)
    frames = [
        render_frame(
            plan,
            maps[t],
            poses[t + 1],
            scans[t],
            poses[: t + 2],
            text=f"{row['start']} {row['episode']}  t={t + 1}",
        )
        for t in range(0, len(maps), every)
    ]
    save_animation(frames, path, fps=10)


def eval_schedule(cfg: DictConfig, plan) -> tuple[str | list[str], int]:
    """``(env.start, episodes)`` for ``eval.starts`` / ``eval.repeats`` on ``plan``.

    ``repeats`` defaults to ``budget.eval_episodes`` from one start and to 1 per start for
    several; for ``uniform``/``random`` it is the number of episodes.
    """
    from mapexplore.envs.factory import ConfigError

    ev = cfg.get("eval") or {}
    starts = ev.get("starts")
    repeats = ev.get("repeats")
    names = [s.name for s in plan.starts]
    if starts is None:
        starts = cfg.env.get("start", "first")
    if OmegaConf.is_list(starts):
        starts = [str(s) for s in starts]
    count = len(starts) if isinstance(starts, list) else len(names) if starts == "all" else 1
    unknown = [
        s
        for s in (starts if isinstance(starts, list) else [starts])
        if s not in (*names, "all", "first", "uniform", "random")
    ]
    if unknown:
        raise ConfigError(
            f"eval.starts: {unknown[0]!r} is not a start of {plan.name} "
            f"(starts: {', '.join(names)}; or all, first, uniform, random)"
        )
    if repeats is None:
        repeats = int(cfg.budget.eval_episodes) if count == 1 else 1
    if int(repeats) < 1:
        raise ConfigError(f"eval.repeats must be at least 1, got {repeats}")
    return starts, count * int(repeats)


class AgentPolicy:
    """A trained agent's noise-free policy, for envs of any plan with its observation layout."""

    def __init__(self, agent_cls, params, agent, obs_dim: int, source: Path | str) -> None:
        self.agent_cls, self.params, self.agent = agent_cls, params, agent
        self.obs_dim, self.source = obs_dim, source

    def make(self, cfg: DictConfig, seed: int):
        from torchrl.envs import InitTracker

        from mapexplore.envs.factory import make_env
        from mapexplore.train import TrainingError

        env = self.agent_cls.prepare_env(make_env(cfg, seed=seed, emit_map=True), self.params)
        env.append_transform(InitTracker())  # recurrent policies read is_init
        obs_dim = env.observation_spec["observation"].shape[-1]
        if obs_dim != self.obs_dim:
            raise TrainingError(
                f"{self.source} was saved with a {self.obs_dim}-dimensional observation; on "
                f"{cfg.env.floorplan} this config gives {obs_dim} (features.parts / "
                "lidar_beams differ)"
            )
        return env, self.agent.eval_policy


class FrontierPolicy:
    """The frontier explorer of ``conf/algo/frontier.yaml``, built for each env's plan."""

    def make(self, cfg: DictConfig, seed: int):
        from mapexplore.agents.frontier import FrontierExplorer, FrontierParams
        from mapexplore.envs.factory import build_dataclass, make_env, make_sim_params

        env = make_env(cfg, seed=seed, emit_map=True)
        params = OmegaConf.to_container(cfg.algo, resolve=True)
        params.pop("name", None)
        robot = make_sim_params(OmegaConf.to_container(cfg.env, resolve=True)).robot
        explorer = FrontierExplorer(
            env.base_env.plan.grid,
            robot.radius,
            robot.max_linear,
            robot.max_angular,
            build_dataclass(FrontierParams, params, "algo"),
        )
        return env, explorer


def load_policy(cfg: DictConfig) -> tuple[object, dict, int]:
    """The policy ``mode=eval`` evaluates, a description and its training frames."""
    from mapexplore.agents import AGENTS
    from mapexplore.envs.factory import ConfigError, build_dataclass, make_env
    from mapexplore.train import TrainingError, check_checkpoint, pick_device

    if cfg.algo.get("name") == "frontier":
        return FrontierPolicy(), {"algo": "frontier"}, 0
    path = cfg.get("checkpoint")
    if not path:
        raise ConfigError(
            "mode=eval needs checkpoint=PATH (a latest.pt or best.pt of a run), "
            "or algo=frontier for the frontier explorer"
        )
    path = Path(str(path)).expanduser()
    if not path.is_file():
        raise ConfigError(f"checkpoint={path}: no such file")
    try:
        state = torch.load(path, weights_only=False, map_location="cpu")
        algo = dict(state["config"]["algo"])
        name = algo.pop("name")
    except Exception as exc:  # a file that is not one of our checkpoints
        raise TrainingError(f"{path} is not a mapexplore checkpoint ({exc})") from exc
    if name not in AGENTS:
        raise TrainingError(f"{path} holds an unknown agent {name!r}")
    agent_cls, params_cls = AGENTS[name]
    params = build_dataclass(params_cls, algo, "algo")
    probe = agent_cls.prepare_env(
        make_env(OmegaConf.merge(cfg, {"env": {"num_envs": None}}), seed=0), params
    )
    obs_dim = probe.observation_spec["observation"].shape[-1]
    check_checkpoint(state, name, obs_dim, path)
    agent = agent_cls(obs_dim, probe.action_spec, params, pick_device("cpu"))
    agent.load_state_dict(state["agent"])
    policy = AgentPolicy(agent_cls, params, agent, obs_dim, path)
    return policy, {"algo": name, "checkpoint": str(path)}, int(state.get("frames", 0))


def evaluate_on(
    cfg: DictConfig,
    source,
    writer,
    env_steps: int,
    out_dir: Path,
    plan: str | None = None,
    eval_set: str = "transfer",
) -> list[dict]:
    """Evaluate ``source`` (:class:`AgentPolicy` or :class:`FrontierPolicy`) on ``plan``
    (default ``env.floorplan``) from ``eval.starts`` x ``eval.repeats``; rows are tagged
    with the plan and start they were measured on."""
    from mapexplore.floorplan import load_floorplan

    plan = str(plan or cfg.env.floorplan)
    starts, episodes = eval_schedule(cfg, load_floorplan(plan))
    single = OmegaConf.merge(cfg, {"env": {"num_envs": None, "floorplan": plan, "start": starts}})
    seed = int(cfg.seed) + 10_000
    env, policy = source.make(single, seed)
    env.set_seed(seed)
    writer.set_plan(env.base_env.plan.name, [s.name for s in env.base_env.plan.starts])
    gif = str((cfg.get("eval") or {}).get("gif", "best"))
    tag = "" if plan == str(cfg.env.floorplan) else f"_{env.base_env.plan.name}"
    return evaluate(
        policy, env, episodes, writer, env_steps, out_dir, gif=gif, tag=tag, eval_set=eval_set
    )


def eval_plans(cfg: DictConfig) -> list[str]:
    """``eval.plans``: the plans an evaluation covers (default: ``env.floorplan``)."""
    plans = (cfg.get("eval") or {}).get("plans") or []
    return [str(p) for p in plans]


def summary_table(rows: list[dict]):
    """Per plan and start: episodes, completeness mean/std, success rate, path and steps."""
    import pandas as pd

    df = pd.DataFrame(rows)
    if df.empty:
        return df
    return (
        df.groupby(["floorplan", "start"], sort=False)
        .agg(
            episodes=("episode", "count"),
            completeness_mean=("map_completeness", "mean"),
            completeness_std=("map_completeness", "std"),
            success_rate=("success", "mean"),
            trajectory_length_m=("trajectory_length_m", "mean"),
            actions=("actions", "mean"),
            crash_steps=("crash_steps", "mean"),
            pose_error_m=("pose_error_m", "mean"),
        )
        .reset_index()
    )


def make_writer(env, out_dir: Path, seed: int):
    """The run's :class:`~mapexplore.records.EpisodeWriter` for ``env``'s plan and rewards."""
    from mapexplore.envs.factory import find_transform
    from mapexplore.records import EpisodeWriter
    from mapexplore.rewards import Reward

    plan = env.base_env.plan
    return EpisodeWriter(
        out_dir / "episodes.csv",
        list(find_transform(env, Reward).terms),
        plan.name,
        [s.name for s in plan.starts],
        seed,
    )


def evaluate_run(cfg: DictConfig, out_dir: Path) -> dict:
    """``mode=eval``: evaluate a checkpoint or the frontier explorer on ``env.floorplan`` (or
    every plan of ``eval.plans``); print and save the per-start table; return the summary."""
    from mapexplore.envs.factory import make_env

    source, info, frames = load_policy(cfg)
    out_dir.mkdir(parents=True, exist_ok=True)
    probe = make_env(OmegaConf.merge(cfg, {"env": {"num_envs": None}}), seed=0)
    writer = make_writer(probe, out_dir, int(cfg.seed))
    rows = []
    for name in eval_plans(cfg) or [str(cfg.env.floorplan)]:
        rows += evaluate_on(cfg, source, writer, frames, out_dir, plan=name, eval_set="final")
    writer.close()
    return finish_evaluation(rows, info, out_dir)


def finish_evaluation(rows: list[dict], info: dict, out_dir: Path) -> dict:
    """Write ``eval_summary.csv`` and ``summary.json`` for evaluation ``rows``; log the table."""
    table = summary_table(rows)
    table.to_csv(out_dir / "eval_summary.csv", index=False)
    log.info("evaluation of %s:\n%s", info["algo"], format_table(table))
    summary = {
        **info,
        "floorplan": rows[0]["floorplan"] if rows else None,
        "eval_episodes": len(rows),
        "eval_map_completeness": float(np.mean([r["map_completeness"] for r in rows])),
        "eval_success_rate": float(np.mean([r["success"] for r in rows])),
        "eval_trajectory_length_m": float(np.mean([r["trajectory_length_m"] for r in rows])),
        "end_reasons": {k: sum(r["end_reason"] == k for r in rows) for k in END_REASONS},
    }
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def format_table(table) -> str:
    """A fixed-width text rendering of :func:`summary_table` for the log."""
    if table.empty:
        return "(no episodes)"
    return table.to_string(index=False, float_format=lambda v: f"{v:.3f}")
