"""Evaluation of any policy on any floor plan: episodes in, result objects out.

A policy comes from a policy source (:mod:`mapexplore.policies`): a trained agent's
noise-free policy or the frontier explorer. ``eval.starts`` picks where episodes begin — the
run's own start (``null``), every start of the plan (``all``), a name or a list of names,
``uniform`` (a start drawn uniformly, random yaw) or ``random`` (any free pose, random yaw) —
and ``eval.repeats`` how many episodes from each. Nothing here writes a file: the run's
:class:`~mapexplore.run.recorder.RunDir` writes the rows, poses, maps and GIFs of an
:class:`Evaluation`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from mapexplore.envs.episode import episode_field
from mapexplore.errors import ConfigError
from mapexplore.protocols import StoppingPolicy

#: ``end_reason`` values: the map reached C; the step limit; the explorer found no
#: reachable frontier left (frontier explorer only).
END_REASONS = ("success", "truncated", "no_frontier")
#: What ``eval.starts`` may name besides a plan's own starts.
START_MODES = ("all", "first", "uniform", "random")


def run_episode(env, policy, max_steps: int):
    """One episode of ``policy`` in a single-robot ``env``; returns ``(trajectory, reason)``.

    ``reason`` is ``None`` when the env ended the episode (success or truncation, read from
    the episode record) or ``"no_frontier"`` when a :class:`StoppingPolicy` (the frontier
    explorer) gave up; its last step is then marked done so
    it gets a row.
    """
    if not isinstance(policy, StoppingPolicy):
        return env.rollout(max_steps + 1, policy, break_when_any_done=True), None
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


@dataclass
class EpisodeResult:
    """One test episode.

    Args:
        last: Its last step (the episode record the row is read from).
        end_reason: ``None`` (read from the record) or ``no_frontier``.
        poses: True poses ``(T + 1, 3)`` from the reset on.
        completeness: Map completeness at each of those poses.
        traj: Every step (with the SLAM map) where a file needs them: the best episode's,
            or all with ``gif="all"``; else ``None``.
        plan: The plan it ran in (the env's source may draw a plan per episode).
    """

    last: object
    end_reason: str | None
    poses: np.ndarray
    completeness: list[float]
    traj: object | None = None
    row: dict | None = None  # set when the recorder writes it
    plan: object | None = None

    @property
    def score(self) -> tuple[float, float]:
        """Highest completeness first, then the shortest path."""
        ep = self.last.get(("next", "episode"))
        completeness = round(float(episode_field(ep, "map_completeness").max()), 6)
        return completeness, -round(float(episode_field(ep, "trajectory_length_m").max()), 4)


@dataclass
class Evaluation:
    """The episodes of one policy on one plan, or on the plans a source drew.

    Args:
        plan: The floor plan they ran on (the first episode's, for a source that varies).
        eval_set: ``periodic``, ``final`` or ``transfer``.
        tag: Suffix of this evaluation's map and GIF files (``""`` on the training plan).
        files: Whether the recorder writes poses, the best map and GIFs (not for periodic
            tests).
    """

    plan: object
    eval_set: str
    tag: str = ""
    files: bool = True
    episodes: list[EpisodeResult] = field(default_factory=list)
    source: object | None = None
    terms: tuple[str, ...] = ()  # the reward terms of the env the episodes ran in

    def best_episode(self) -> EpisodeResult | None:
        kept = [e for e in self.episodes if e.traj is not None]
        return max(kept, key=lambda e: e.score) if kept else None


def evaluate(
    policy, env, episodes: int, eval_set: str = "final", keep: str = "best", tag: str = ""
) -> Evaluation:
    """Run ``episodes`` noise-free episodes of ``policy`` in single-robot ``env``.

    ``keep`` is which episodes keep every step for the files: ``best``, ``all`` or ``none``
    (periodic tests). ``env`` must emit the map (``make_env(..., emit_map=True)``) unless
    ``keep="none"``.
    """
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from mapexplore.envs.factory import find_transform, reward_terms
    from mapexplore.envs.step import EpisodeStep

    base = env.base_env
    result = Evaluation(base.plan, eval_set, tag, files=keep != "none", source=base.source,
                        terms=tuple(reward_terms(env)))  # fmt: skip
    max_steps = find_transform(env, EpisodeStep).max_steps
    if isinstance(policy, torch.nn.Module):
        policy.eval()
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(episodes):
            traj, reason = run_episode(env, policy, max_steps)
            poses = torch.cat([traj["true_pose"][:1], traj["next", "true_pose"]]).numpy()
            comp = torch.cat([traj["map_completeness"][:1], traj["next", "map_completeness"]])
            last = traj[-1:].exclude(("next", "slam_map"), "slam_map")
            ep = EpisodeResult(last, reason, poses, comp.reshape(-1).tolist(), plan=base.plan)
            if not result.episodes:
                result.plan = base.plan  # a source that varies drew it at the reset
            best = result.best_episode()
            if keep == "all" or (keep == "best" and (best is None or ep.score > best.score)):
                ep.traj = traj
                if keep == "best" and best is not None:
                    best.traj = None
            result.episodes.append(ep)
    return result


def eval_schedule(cfg: DictConfig, plan) -> tuple[str | list[str], int]:
    """``(env.start, episodes)`` for ``eval.starts`` / ``eval.repeats`` on ``plan``.

    ``repeats`` defaults to ``budget.eval_episodes`` from one start and to 1 per start for
    several; for ``uniform``/``random`` it is the number of episodes.
    """
    starts, repeats = cfg.eval.starts, cfg.eval.repeats
    names = [s.name for s in plan.starts]
    if starts is None:
        starts = cfg.env.start
    if OmegaConf.is_list(starts):
        starts = [str(s) for s in starts]
    listed = starts if isinstance(starts, list) else [starts]
    unknown = [s for s in listed if s not in (*names, *START_MODES)]
    if unknown:
        raise ConfigError(
            f"eval.starts: {unknown[0]!r} is not a start of {plan.name} "
            f"(starts: {', '.join(names)}; or {', '.join(START_MODES)})"
        )
    count = len(starts) if isinstance(starts, list) else len(names) if starts == "all" else 1
    if repeats is None:
        repeats = int(cfg.budget.eval_episodes) if count == 1 else 1
    if int(repeats) < 1:
        raise ConfigError(f"eval.repeats must be at least 1, got {repeats}")
    return starts, count * int(repeats)


def evaluate_on(cfg: DictConfig, source, plan=None, eval_set: str = "transfer"):
    """Evaluate a policy source on ``plan`` (default ``env.floorplan``) from ``eval.starts``
    x ``eval.repeats``; returns the :class:`Evaluation`. A many-plan source (a list,
    directory, glob or ``gen:FAMILY/SPLIT``) gives each episode a plan it draws, seeded."""
    from mapexplore.floorplan.sources import open_source

    spec = _spec(cfg.env.floorplan if plan is None else plan)
    plans = open_source(spec)
    starts, episodes = _varying_schedule(cfg) if plans.varies else eval_schedule(cfg, plans.plan)
    changes = {"env": {"num_envs": None, "floorplan": spec, "start": starts}}
    if cfg.eval.steps_per_m2 is not None and not plans.varies:  # T scaled to its free area
        changes["episode"] = {"max_steps": episode_steps(cfg, plans.plan)}
    single = OmegaConf.merge(cfg, {"env": {"floorplan": None}}, changes)
    seed = int(cfg.seed) + 10_000
    env, policy = source.make(single, seed)
    env.set_seed(seed)
    tag = "" if spec == _spec(cfg.env.floorplan) else f"_{env.base_env.source.name}"
    keep = "all" if str(cfg.eval.gif) == "all" else "best"
    return evaluate(policy, env, episodes, eval_set=eval_set, keep=keep, tag=tag)


def _spec(floorplan) -> str | list[str]:
    """``env.floorplan`` (or a plan given instead) as a string or a list of strings."""
    many = OmegaConf.is_list(floorplan) or isinstance(floorplan, list)
    return [str(p) for p in floorplan] if many else str(floorplan)


def _varying_schedule(cfg: DictConfig) -> tuple[str, int]:
    """``(env.start, episodes)`` on a source that draws a plan per episode: a start mode (the
    plans' start names differ), ``eval.repeats`` (default ``budget.eval_episodes``) episodes."""
    starts = cfg.eval.starts if cfg.eval.starts is not None else cfg.env.start
    if OmegaConf.is_list(starts) or str(starts) not in START_MODES:
        raise ConfigError(
            f"eval.starts: {starts!r} on plans drawn per episode; use one of "
            f"{', '.join(START_MODES)}"
        )
    repeats = cfg.eval.repeats if cfg.eval.repeats is not None else cfg.budget.eval_episodes
    return str(starts), int(repeats)


#: The fewest steps an episode gets when T follows the free area (``eval.steps_per_m2``).
MIN_EPISODE_STEPS = 100


def episode_steps(cfg: DictConfig, plan) -> int:
    """T of a test episode on ``plan``: ``eval.steps_per_m2`` per m² of free area, at least
    :data:`MIN_EPISODE_STEPS`."""
    return max(MIN_EPISODE_STEPS, math.ceil(cfg.eval.steps_per_m2 * plan.free_area_m2))


def eval_plans(cfg: DictConfig) -> list[str]:
    """``eval.plans`` and, with ``eval.generated_family``, the first
    ``eval.generated_count`` plans of that family's ``eval.generated_split``: the plans an
    evaluation covers (none: ``env.floorplan``)."""
    ev = cfg.eval
    plans = [str(p) for p in ev.plans]
    if ev.generated_family is not None:
        family, split = ev.generated_family, ev.generated_split
        plans += [f"gen:{family}/{split}/{i}" for i in range(int(ev.generated_count))]
    return plans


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


def mean_of(rows: list[dict], key: str) -> float | None:
    return float(np.mean([r[key] for r in rows])) if rows else None


def per_plan(rows: list[dict]) -> dict:
    """``{plan: {episodes, map_completeness, success_rate}}`` of evaluation rows."""
    out = {}
    for plan in dict.fromkeys(r["floorplan"] for r in rows):
        mine = [r for r in rows if r["floorplan"] == plan]
        out[plan] = {
            "episodes": len(mine),
            "map_completeness": mean_of(mine, "map_completeness"),
            "success_rate": mean_of(mine, "success"),
        }
    return out


def evaluation_summary(rows: list[dict], info: dict) -> dict:
    """The summary of evaluation ``rows`` (``summary.json`` of ``mode=eval``)."""
    return {
        **info,
        "floorplan": rows[0]["floorplan"] if rows else None,
        "eval_episodes": len(rows),
        "eval_map_completeness": mean_of(rows, "map_completeness"),
        "eval_success_rate": mean_of(rows, "success"),
        "eval_trajectory_length_m": mean_of(rows, "trajectory_length_m"),
        "end_reasons": {k: sum(r["end_reason"] == k for r in rows) for k in END_REASONS},
    }


def format_table(table) -> str:
    """A fixed-width text rendering of :func:`summary_table` for the log."""
    if table.empty:
        return "(no episodes)"
    return table.to_string(index=False, float_format=lambda v: f"{v:.3f}")
