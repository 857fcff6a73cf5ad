"""Environment speed: ``python -m mapexplore.benchmark`` prints one JSON line.

Measured through the TorchRL env with the ground-truth mapping transform on ``apartment``, the
720-beam lidar and random actions, driven by ``step_and_maybe_reset`` (what TorchRL's
collectors call), pinned to one core with one torch thread.

Each figure is the best of ``--repeat`` timed runs (the ``timeit`` convention: the machine
can only slow a run down); ``*_median`` keys give the median. Keys: ``steps_per_s_1`` (one
robot), ``robot_steps_per_s_16`` (a natively batched env of 16),
``serial_robot_steps_per_s_16`` (16 single envs in a ``SerialEnv``, for comparison),
``base_steps_per_s_1`` (one robot without mapping) and ``us_per_robot_step`` for physics,
lidar and mapping measured on their own.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np
import torch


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


def _best(measure, repeat: int) -> tuple[float, float]:
    runs = sorted(measure() for _ in range(max(repeat, 1)))
    return round(runs[-1], 1), round(runs[len(runs) // 2], 1)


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
    figures = {
        "steps_per_s_1": lambda: steps_per_second(single, steps),
        "robot_steps_per_s_16": lambda: 16 * steps_per_second(batched, max(steps // 16, 20)),
        "serial_robot_steps_per_s_16": lambda: (
            16 * steps_per_second(serial, max(steps // 32, 10), warmup=5)
        ),
        "base_steps_per_s_1": lambda: steps_per_second(base, steps),
    }
    for key, measure in figures.items():
        result[key], result[f"{key}_median"] = _best(measure, repeat)
    serial.close()
    result["us_per_robot_step"] = component_times(plan)
    result["machine"] = f"{platform.machine()} {platform.processor() or ''}".strip()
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
    args = parser.parse_args(argv)
    print(json.dumps(run(args.steps, args.floorplan, args.repeat)))


if __name__ == "__main__":
    main()
