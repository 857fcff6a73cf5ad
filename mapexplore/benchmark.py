"""Environment speed: ``python -m mapexplore.benchmark`` prints one JSON line.

Measured through the TorchRL env with the ground-truth mapping transform on ``apartment``, the
720-beam lidar and random actions, driven by ``step_and_maybe_reset`` (what TorchRL's
collectors call), pinned to one core with one torch thread.

Each figure is the best of ``--repeat`` timed runs (the ``timeit`` convention: the machine
can only slow a run down); ``*_median`` keys give the median. Keys: ``steps_per_s_1`` (one
robot), ``robot_steps_per_s_16`` (a natively batched env of 16),
``serial_robot_steps_per_s_16`` (16 single envs in a ``SerialEnv``, for comparison),
``base_steps_per_s_1`` (one robot without mapping), ``robot_steps_per_s_64``, and
``us_per_robot_step`` for physics, lidar and mapping measured on their own. The env training
steps — the full ``make_env`` with the default curiosity reward and features — gives
``train_env_steps_per_s_1``, ``train_env_robot_steps_per_s_16`` and ``_64``, their ratios to
the simulator with mapping (``train_env_ratio_*``, timed in back-to-back pairs within the run:
:func:`paired_ratio`) and
``us_per_env_step_transforms_*``: the microseconds each transform adds to an env step, and
``us_per_env_step_stages_*``: the stages of the training env's one pass after mapping
(episode rules, features, reward, metrics, write) and the TorchRL bookkeeping left over
(:func:`stage_times`).
``mixed_plans_robot_steps_per_s_16`` and ``_64`` time the training env with each robot
drawing its own plan (16 generated ``rooms`` plans), ``mixed_plans_ratio_*`` against the
same batch in one plan, over the same plans (:func:`mixed_plan_figures`).
``generate_ms_per_plan_*`` time the plan generator. ``machine`` is the host line of
:func:`mapexplore.host.describe`. With ``--train``:
``ddpg_updates_per_s`` (thesis DDPG, batch 64) and ``train_wall_s_per_10k_frames`` of a real
training run. ``--collectors`` prints only the collectors' frames per second against the
number of worker processes (:func:`collector_figures`).
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import subprocess
import sys
import time

import numpy as np
import torch

from mapexplore.host import describe


def _pin_one_core() -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    torch.set_num_threads(1)


def _random_actions(env, steps: int, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    lo, hi = env.action_spec.space.low, env.action_spec.space.high
    return lo + (hi - lo) * torch.rand((steps, *lo.shape), generator=g)


def steps_per_second(env, steps: int, warmup: int = 50, seed: int = 0) -> float:
    """Env steps per second under ``step_and_maybe_reset`` with random actions."""
    actions = _random_actions(env, steps + warmup, seed)
    td = env.reset()
    for k in range(warmup):
        td["action"] = actions[k]
        _, td = env.step_and_maybe_reset(td)
    t0 = time.perf_counter()
    for k in range(warmup, warmup + steps):
        td["action"] = actions[k]
        _, td = env.step_and_maybe_reset(td)
    return steps / (time.perf_counter() - t0)


class Stepper:
    """An env driven on with random actions, one timed window at a time: each window goes on
    from where the last stopped, so that windows together cover whole episodes (and their
    resets) as one long run does."""

    def __init__(self, env, scale: int = 1, seed: int = 0, warmup: int = 20) -> None:
        self.env, self.scale = env, scale
        self.actions = _random_actions(env, 4096, seed)
        self.k = 0
        self.td = env.reset()
        self.rate(warmup)

    def rate(self, steps: int) -> float:
        """Robot-steps per second (env steps times ``scale``) over the next ``steps``."""
        env, actions, td = self.env, self.actions, self.td
        t0 = time.perf_counter()
        for _ in range(steps):
            td["action"] = actions[self.k % len(actions)]
            self.k += 1
            _, td = env.step_and_maybe_reset(td)
        self.td = td
        return self.scale * steps / (time.perf_counter() - t0)


def component_times(plan_name: str = "apartment", reps: int = 300) -> dict[str, float]:
    """Microseconds per robot-step of physics, lidar and mapping on their own."""
    from mapexplore.envs.explore import RobotBatch, SimParams
    from mapexplore.floorplan import load_floorplan
    from mapexplore.slam.mappers import GroundTruthMapper

    plan = load_floorplan(plan_name)
    sim = SimParams()
    robots = RobotBatch(plan, 1, sim, "all", seed=0)
    mapper = GroundTruthMapper(plan, 1, sim.lidar)
    scan, odom, true = robots.reset(np.array([0]))
    mapper.reset(np.array([0]), scan, odom, true)
    rng = np.random.default_rng(0)
    acts = rng.uniform(sim.robot.action_low, sim.robot.action_high, (reps, 1, 2))
    out = {"physics": 0.0, "lidar": 0.0, "mapping": 0.0}
    for a in acts:
        t0 = time.perf_counter()
        robots.world.step(a)
        true = robots.world.poses()
        t1 = time.perf_counter()
        scan = robots.lidar.scan(true, rng)
        t2 = time.perf_counter()
        mapper.update(scan, true, true)
        t3 = time.perf_counter()
        out["physics"] += t1 - t0
        out["lidar"] += t2 - t1
        out["mapping"] += t3 - t2
    return {k: round(v / reps * 1e6, 1) for k, v in out.items()}


@functools.cache
def _default_config():
    from hydra import compose, initialize_config_dir

    from mapexplore.__main__ import CONFIG_PATH
    from mapexplore.config import register_resolvers

    register_resolvers()
    with initialize_config_dir(config_dir=CONFIG_PATH, version_base="1.3"):
        return compose("config")


def training_env(plan: str | list[str], num_envs: int | None):
    """The env training steps: the full :func:`~mapexplore.envs.factory.make_env` of the
    default config (curiosity reward, the thesis's features) on ``plan`` (any plan source)."""
    from omegaconf import OmegaConf

    from mapexplore.envs.factory import make_env

    cfg = OmegaConf.merge(_default_config(), {"env": {"floorplan": plan}})
    return make_env(cfg, num_envs=num_envs)


#: The plans of the mixed-plans figures: the first 16 test plans of the ``rooms`` family.
MIXED_PLANS = [f"gen:rooms/test/{i}" for i in range(16)]


def mixed_plan_figures(steps: int, repeat: int) -> dict:
    """``mixed_plans_robot_steps_per_s_{16,64}``: a training env whose robots each draw their
    own plan from :data:`MIXED_PLANS`, and ``mixed_plans_ratio_*``: that rate over the rate
    of the same batch in one plan, over the same plans, each cycle pairing the mixed batch
    with every plan's (:func:`cycled_ratio`); ``one_plan_robot_steps_per_s_*`` is the
    harmonic mean of the 16 one-plan rates (the rate of spending equal time on each)."""

    def rate(env, n: int) -> tuple[float, float]:
        return _best(lambda: n * steps_per_second(env, max(steps // n, 10)), repeat)

    out = {}
    for n in (16, 64):
        mixed = training_env(MIXED_PLANS, n)
        best, median = rate(mixed, n)
        out[f"mixed_plans_robot_steps_per_s_{n}"] = best
        out[f"mixed_plans_robot_steps_per_s_{n}_median"] = median
        singles = [training_env(p, n) for p in MIXED_PLANS]
        rates = [rate(env, n)[0] for env in singles]
        one = len(rates) / sum(1.0 / r for r in rates)
        out[f"one_plan_robot_steps_per_s_{n}"] = round(one, 1)
        # paired: each cycle times the mixed batch against each one-plan batch in turn
        window = max(steps // (2 * n), 5)
        mixed_run, single_runs = Stepper(mixed, n), [Stepper(e, n) for e in singles]
        paired = cycled_ratio(
            lambda w=window, run=mixed_run: run.rate(w),
            [lambda w=window, run=run: run.rate(w) for run in single_runs],
        )
        _put_ratio(out, f"mixed_plans_ratio_{n}", paired)
    return out


def transform_times(env, steps: int = 300) -> dict[str, float]:
    """Microseconds per env step spent in each transform of ``env`` (its ``_step``)."""
    from torchrl.envs import Compose

    def leaves(t):
        return [x for c in t for x in leaves(c)] if isinstance(t, Compose) else [t]

    steps_per_second(env, 10, warmup=0)  # first steps (lazy set-up) are not what is measured
    spent: dict[str, float] = {}
    for t in leaves(env.transform):
        name, inner = type(t).__name__, t._step

        def timed(td, next_td, inner=inner, name=name):
            t0 = time.perf_counter()
            out = inner(td, next_td)
            spent[name] = spent.get(name, 0.0) + time.perf_counter() - t0
            return out

        t._step = timed
    steps_per_second(env, steps, warmup=0)
    for t in leaves(env.transform):
        del t._step  # the class's method again
    return {k: round(v / steps * 1e6, 1) for k, v in sorted(spent.items(), key=lambda x: -x[1])}


def stage_times(env, base, steps: int = 300) -> dict[str, float]:
    """Microseconds per env step of each stage of the training env ``env`` after mapping
    (:data:`~mapexplore.envs.step.STAGES`), and ``torchrl_bookkeeping``: what is left of
    ``env``'s step once the simulator with mapping (``base``, the same plan and batch) and
    those stages are taken away (the tensordict copies and checks of a step with more keys)."""
    from mapexplore.envs.factory import find_transform
    from mapexplore.envs.step import EpisodeStep

    fused = find_transform(env, EpisodeStep)
    steps_per_second(env, 10, warmup=0)  # first steps (lazy set-up) are not what is measured
    base_us = 1e6 / steps_per_second(base, steps, warmup=10)
    fused.profile = {}
    try:
        train_us = 1e6 / steps_per_second(env, steps, warmup=0)
        out = {k: v / steps * 1e6 for k, v in fused.profile.items()}
    finally:
        fused.profile = None
    out["torchrl_bookkeeping"] = train_us - base_us - sum(out.values())
    return {k: round(v, 1) for k, v in out.items()}


def generator_times(count: int = 50) -> dict[str, float]:
    """Milliseconds per generated plan of each family (validation and rasterisation of the
    free area included), over plans 0 .. count - 1 of the test split."""
    from mapexplore.floorplan.generate import FAMILIES, generate

    out = {}
    for family in FAMILIES:
        t0 = time.perf_counter()
        for i in range(count):
            generate(family, "test", i)
        out[f"generate_ms_per_plan_{family}"] = round((time.perf_counter() - t0) / count * 1e3, 2)
    return out


def _best(measure, repeat: int) -> tuple[float, float]:
    runs = sorted(measure() for _ in range(max(repeat, 1)))
    return round(runs[-1], 1), round(runs[len(runs) // 2], 1)


def _median_quartiles(ratios: list[float]) -> dict[str, float]:
    q1, med, q3 = np.percentile(ratios, [25, 50, 75])
    return {"ratio": round(float(med), 3), "q1": round(float(q1), 3), "q3": round(float(q3), 3)}


def paired_ratio(top, bottom, rounds: int = 15) -> dict[str, float]:
    """The ratio ``top() / bottom()`` of two rates, measured in pairs back to back.

    Each round times ``top`` and ``bottom`` one right after the other (in alternating order),
    in windows of a fraction of a second, and gives one ratio; the figure is the median of
    the rounds' ratios, with their quartiles. This machine's speed moves by up to 2x from
    minute to minute; a pair shares its minute, so the drift cancels in each ratio, where
    rates timed minutes apart (best of three each) gave ratios that moved by more than the
    effects they measure.

    Args:
        top, bottom: Callables returning a rate (each times one short window).
        rounds: Pairs timed.
    """
    ratios = []
    for r in range(rounds):
        if r % 2 == 0:
            a = top()
            b = bottom()
        else:
            b = bottom()
            a = top()
        ratios.append(a / b)
    return _median_quartiles(ratios)


def cycled_ratio(top, bottoms, cycles: int = 8) -> dict[str, float]:
    """The ratio of ``top``'s rate to the harmonic mean of the rates of ``bottoms`` (one
    env per plan), measured in pairs back to back.

    Each cycle pairs ``top`` with each of ``bottoms`` in turn (as :func:`paired_ratio`
    does, in alternating order), all windows of the same number of steps, and gives one
    ratio: the bottoms' time over the top's, which is ``top`` over the bottoms' harmonic
    mean in that cycle. The figure is the median of the cycles' ratios, with their
    quartiles. Each cycle covers every plan, so a ratio does not move with the plan it was
    paired with; drift slower than a cycle (a few seconds) cancels in it.

    Args:
        top: Callable returning a rate (one window).
        bottoms: Callables returning rates (one window each).
        cycles: Cycles timed.
    """
    ratios = []
    for c in range(cycles):
        t_top = t_bottom = 0.0
        for k, bottom in enumerate(bottoms):
            if (c + k) % 2 == 0:
                a = top()
                b = bottom()
            else:
                b = bottom()
                a = top()
            t_top, t_bottom = t_top + 1.0 / a, t_bottom + 1.0 / b
        ratios.append(t_bottom / t_top)
    return _median_quartiles(ratios)


def _put_ratio(result: dict, key: str, paired: dict[str, float]) -> None:
    result[key] = paired["ratio"]
    result[f"{key}_quartiles"] = [paired["q1"], paired["q3"]]


def collector_figures(frames: int = 4000, workers: tuple[int, ...] = (1, 2)) -> dict:
    """Frames per second that TorchRL's collectors gather from the default training env
    (DDPG's exploring policy, ``train.num_envs`` robots per env), no updates:
    ``collector_frames_per_s_single`` (this process) and ``collector_frames_per_s_multi_<w>``
    (``MultiSyncCollector`` over ``w`` processes, one torch thread each). The first batch
    (start-up) is not timed."""
    from omegaconf import OmegaConf

    from mapexplore.run.training import ResumableCollector, make_parts, worker_collector

    out = {}
    for kind, count in [("single", 1), *[("multi", w) for w in workers]]:
        cfg = OmegaConf.merge(
            _default_config(), {"train": {"collector": kind, "workers": count}, "device": "cpu"}
        )
        parts = make_parts(cfg, 0, torch.device("cpu"))
        batch = 100 * count
        kw = {"frames_per_batch": batch, "total_frames": frames + batch,
              "init_random_frames": 0, "device": parts.device}  # fmt: skip
        if kind == "single":
            collector = ResumableCollector(parts.env, parts.agent.explore, **kw)
        else:
            collector = worker_collector(cfg, parts, 0, kw)
        it, n = iter(collector), 0
        next(it)
        t0 = time.perf_counter()
        for data in it:
            n += data.numel()
        name = "single" if kind == "single" else f"multi_{count}"
        out[f"collector_frames_per_s_{name}"] = round(n / (time.perf_counter() - t0), 1)
        collector.shutdown()
    return out


def training_figures(frames: int = 10_000, updates: int = 200) -> dict:
    """DDPG (thesis preset) gradient updates per second on a random batch, and the wall time
    of a real training run of ``frames`` env steps (``budget=short`` ratios, maze,
    curiosity), with one torch thread."""
    import tempfile
    from pathlib import Path

    from hydra import compose, initialize_config_dir
    from tensordict import TensorDict

    from mapexplore.__main__ import CONFIG_PATH
    from mapexplore.agents.ddpg import DDPGAgent, DDPGParams
    from mapexplore.config import register_resolvers
    from mapexplore.jobs.train import train

    register_resolvers()
    conf = CONFIG_PATH
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        cfg = compose(
            "config",
            overrides=[
                "mode=train",
                "logger=none",
                "device=cpu",
                f"budget.frames={frames}",
                f"budget.eval_every={10 * frames}",
                "budget.eval_episodes=1",
            ],
        )
    env_spec = __import__("mapexplore.envs.factory", fromlist=["make_env"]).make_env(cfg)
    obs_dim = env_spec.observation_spec["observation"].shape[-1]
    agent = DDPGAgent(obs_dim, env_spec.action_spec, DDPGParams(), torch.device("cpu"))
    b = 64
    batch = TensorDict(
        {
            "observation": torch.randn(b, obs_dim),
            "action": torch.rand(b, 2) * 0.2,
            ("next", "observation"): torch.randn(b, obs_dim),
            ("next", "reward"): torch.randn(b, 1),
            ("next", "done"): torch.zeros(b, 1, dtype=torch.bool),
            ("next", "terminated"): torch.zeros(b, 1, dtype=torch.bool),
        },
        batch_size=[b],
    )
    for _ in range(5):
        agent.update(batch)
    t0 = time.perf_counter()
    for _ in range(updates):
        agent.update(batch)
    per_s = updates / (time.perf_counter() - t0)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        summary = train(cfg, Path(tmp))
        wall = time.perf_counter() - t0
    ratio = cfg.budget.updates_per_batch / cfg.budget.frames_per_batch
    return {
        "ddpg_updates_per_s": round(per_s, 1),
        "train_frames": summary["frames"],
        "train_updates_per_frame": ratio,
        "train_wall_s": round(wall, 1),
        "train_wall_s_per_10k_frames": round(wall * 10_000 / summary["frames"], 1),
    }


def rbpf_figures(plan: str = "apartment", steps: int = 600, repeat: int = 3) -> dict:
    """Env steps/s with ``slam=rbpf`` at 10, 30 and 80 particles, driven by the scripted
    explorer (a realistic drive: a scan is processed after 0.05 m or 0.05 rad), plus 80
    particles under random actions (a scan nearly every step); and the filter's memory."""
    from functools import partial

    from mapexplore.envs.factory import find_transform, make_base_env
    from mapexplore.envs.transforms import MappingTransform
    from mapexplore.floorplan import load_floorplan
    from mapexplore.rollout import WallAvoider
    from mapexplore.slam.rbpf import RBPFMapper

    _pin_one_core()
    fp = load_floorplan(plan)
    out: dict = {}

    def scripted(env, n: int) -> float:
        policy = WallAvoider(seed=0)
        td = env.reset()
        t0 = time.perf_counter()
        for _ in range(n):
            td["action"] = torch.as_tensor(policy(td["scan"].numpy()), dtype=torch.float32)
            _, td = env.step_and_maybe_reset(td)
        return n / (time.perf_counter() - t0)

    for particles in (10, 30, 80):
        env = make_base_env(fp, seed=0, mapper=partial(RBPFMapper, particles=particles))
        scripted(env, 20)  # compile and warm up
        best, median = _best(lambda env=env: scripted(env, steps), repeat)
        out[f"rbpf_steps_per_s_{particles}"], out[f"rbpf_steps_per_s_{particles}_median"] = (
            best,
            median,
        )
        mapper = find_transform(env, MappingTransform).mapper
        out[f"rbpf_memory_mb_{particles}"] = round(mapper.memory_bytes() / 2**20, 1)
        if particles == 80:
            out["rbpf_steps_per_s_80_random_actions"] = steps_per_second(env, steps // 2, warmup=10)
    return out


def run(steps: int = 3000, plan: str = "apartment", repeat: int = 3) -> dict:
    from torchrl.envs import SerialEnv

    from mapexplore.envs.explore import ExploreEnv
    from mapexplore.envs.factory import make_base_env
    from mapexplore.floorplan import load_floorplan

    _pin_one_core()
    fp = load_floorplan(plan)
    result = {"floorplan": plan, "num_beams": 720, "slam": "ground_truth"}
    single = make_base_env(fp, seed=0)
    batched = make_base_env(fp, num_envs=16, seed=0)
    serial = SerialEnv(16, lambda: make_base_env(fp, seed=0))
    base = ExploreEnv(fp, seed=0)
    batched64 = make_base_env(fp, num_envs=64, seed=0)
    train1, train16, train64 = (training_env(plan, n) for n in (None, 16, 64))
    figures = {
        "steps_per_s_1": lambda: steps_per_second(single, steps),
        "robot_steps_per_s_16": lambda: 16 * steps_per_second(batched, max(steps // 16, 20)),
        "serial_robot_steps_per_s_16": lambda: (
            16 * steps_per_second(serial, max(steps // 32, 10), warmup=5)
        ),
        "base_steps_per_s_1": lambda: steps_per_second(base, steps),
        "robot_steps_per_s_64": lambda: 64 * steps_per_second(batched64, max(steps // 64, 10)),
        "train_env_steps_per_s_1": lambda: steps_per_second(train1, steps),
        "train_env_robot_steps_per_s_16": lambda: (
            16 * steps_per_second(train16, max(steps // 16, 20))
        ),
        "train_env_robot_steps_per_s_64": lambda: (
            64 * steps_per_second(train64, max(steps // 64, 10))
        ),
    }
    for key, measure in figures.items():
        result[key], result[f"{key}_median"] = _best(measure, repeat)
    serial.close()
    # The targets are ratios, each timed in back-to-back pairs within this run, so that the
    # machine's drift cancels (paired_ratio).
    # windows of about a quarter of a second: long against switching envs' caches, short
    # against the drift
    w1, w16, w64 = max(steps // 6, 50), max(steps // 20, 10), max(steps // 75, 5)
    s1, t1 = Stepper(single), Stepper(train1)
    s16, t16 = Stepper(batched, 16), Stepper(train16, 16)
    s64, t64 = Stepper(batched64, 64), Stepper(train64, 64)
    _put_ratio(result, "train_env_ratio_1", paired_ratio(lambda: t1.rate(w1), lambda: s1.rate(w1)))
    _put_ratio(result, "train_env_ratio_16", paired_ratio(
        lambda: t16.rate(w16), lambda: s16.rate(w16)
    ))  # fmt: skip
    _put_ratio(result, "train_env_ratio_64", paired_ratio(
        lambda: t64.rate(w64), lambda: s64.rate(w64)
    ))  # fmt: skip
    _put_ratio(result, "robot_steps_ratio_64_to_16", paired_ratio(
        lambda: s64.rate(w64), lambda: s16.rate(w16)
    ))  # fmt: skip
    _put_ratio(result, "train_env_robot_steps_ratio_64_to_16", paired_ratio(
        lambda: t64.rate(w64), lambda: t16.rate(w16)
    ))  # fmt: skip
    result["us_per_env_step_transforms_1"] = transform_times(train1)
    result["us_per_env_step_transforms_16"] = transform_times(train16, max(steps // 16, 20))
    result["us_per_env_step_stages_1"] = stage_times(train1, single)
    result["us_per_env_step_stages_16"] = stage_times(train16, batched, max(steps // 16, 20))
    result["us_per_robot_step"] = component_times(plan)
    result.update(mixed_plan_figures(steps, repeat))
    result.update(generator_times())
    result["machine"] = describe()
    result["torch"] = torch.__version__
    return result


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m mapexplore.benchmark",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--steps", type=int, default=3000, help="steps for the 1-robot figure")
    parser.add_argument("--floorplan", default="apartment")
    parser.add_argument("--repeat", type=int, default=3, help="timed runs per figure")
    parser.add_argument(
        "--train", action="store_true", help="also time DDPG updates and a real training run"
    )
    parser.add_argument("--train-frames", type=int, default=10_000)
    parser.add_argument(
        "--rbpf", action="store_true", help="also time slam=rbpf at 10, 30 and 80 particles"
    )
    parser.add_argument(
        "--collectors",
        action="store_true",
        help="only time TorchRL's collectors: one process, and 1 and 2 worker processes",
    )
    parser.add_argument("--train-only", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.collectors:  # all cores: the workers are processes
        torch.set_num_threads(1)
        print(json.dumps({"machine": describe(), **collector_figures()}))
        return
    if args.train_only:
        _pin_one_core()
        print(json.dumps(training_figures(args.train_frames)))
        return
    result = run(args.steps, args.floorplan, args.repeat)
    if args.rbpf:
        result.update(rbpf_figures(args.floorplan, repeat=args.repeat))
    if args.train:
        # In a fresh process: after a SerialEnv has run, autograd in the same process was
        # measured ~60x slower (48 -> 0.7 DDPG updates/s) with torch 2.13 / torchrl 0.15.
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "mapexplore.benchmark",
                "--train-only",
                "--train-frames",
                str(args.train_frames),
            ],
            capture_output=True,
            text=True,
            check=True,
        )
        result.update(json.loads(proc.stdout.strip().splitlines()[-1]))
    print(json.dumps(result))


if __name__ == "__main__":
    main()
