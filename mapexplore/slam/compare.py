"""Drive one scripted trajectory through a plan and map it with every mapper.

``python -m mapexplore.slam.compare --plan apartment --steps 600 --out runs/slam_compare``
(600 control steps of 0.2 s = a 2-minute drive, by the scripted wall-avoiding explorer) feeds
the same scans and odometry to the ground-truth, dead-reckoning (``odometry``) and particle
filter (``rbpf``) mappers and writes:

* ``pose_error.png``: position error against the true pose over time, per mapper, and N_eff;
* ``maps.png``: the three final maps side by side;
* ``slam_compare.json``: absolute trajectory error (RMSE of the position error), final
  error, the RBPF's agreement with the ground-truth map on the cells both call known, its
  resampling count, time per step and memory.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from mapexplore.envs.explore import RobotBatch, SimParams
from mapexplore.floorplan import load_floorplan
from mapexplore.rollout import WallAvoider
from mapexplore.slam.grid import OCCUPIED, UNKNOWN
from mapexplore.slam.mappers import GroundTruthMapper, OdometryMapper
from mapexplore.slam.rbpf import RBPFMapper, RBPFParams


def drive(plan, steps: int, seed: int = 0, sim: SimParams | None = None):
    """The scripted drive: ``(scans, odom, true)`` arrays of ``steps + 1`` readings."""
    sim = sim or SimParams()
    robots = RobotBatch(plan, 1, sim, plan.starts[0].name, seed)
    policy = WallAvoider(sim.robot.max_linear, sim.robot.max_angular, seed=seed)
    scan, odom, true = robots.reset(np.arange(1))
    scans, odoms, trues = [scan[0].copy()], [odom[0].copy()], [true[0].copy()]
    for _ in range(steps):
        scan, odom, true, _ = robots.step(policy(scan[0])[None])
        scans.append(scan[0].copy())
        odoms.append(odom[0].copy())
        trues.append(true[0].copy())
    return np.array(scans), np.array(odoms), np.array(trues), sim


def map_agreement(a: np.ndarray, b: np.ndarray) -> float:
    """Share of the cells known in both ternary maps on which they agree (free/occupied)."""
    both = (a != UNKNOWN) & (b != UNKNOWN)
    return float(((a == OCCUPIED) == (b == OCCUPIED))[both].mean()) if both.any() else 0.0


def compare(plan_name: str, steps: int, seed: int = 0, params: RBPFParams | None = None) -> dict:
    """Run every mapper on one drive; return errors, curves and final maps."""
    plan = load_floorplan(plan_name)
    scans, odoms, trues, sim = drive(plan, steps, seed)
    mappers = {
        "ground_truth": GroundTruthMapper(plan, 1, sim.lidar),
        "odometry": OdometryMapper(plan, 1, sim.lidar),
        "rbpf": RBPFMapper(plan, 1, sim.lidar, params=params or RBPFParams(seed=seed)),
    }
    errors = {k: np.zeros(steps + 1) for k in mappers}
    n_eff, seconds = np.zeros(steps + 1), {}
    for name, m in mappers.items():
        t0 = time.perf_counter()
        m.reset(np.arange(1), scans[:1], odoms[:1], trues[:1])
        errors[name][0] = np.hypot(*(m.pose[0, :2] - trues[0, :2]))
        for t in range(1, steps + 1):
            m.update(scans[t : t + 1], odoms[t : t + 1], trues[t : t + 1])
            errors[name][t] = np.hypot(*(m.pose[0, :2] - trues[t, :2]))
            if name == "rbpf":
                n_eff[t] = m.diagnostics()["n_eff"][0]
        seconds[name] = (time.perf_counter() - t0) / steps
    maps = {k: m.ternary(0) for k, m in mappers.items()}
    rbpf = mappers["rbpf"]
    metrics = {
        "plan": plan.name,
        "steps": steps,
        "drive_m": float(np.hypot(*np.diff(trues[:, :2], axis=0).T).sum()),
        "particles": rbpf.params.particles,
        **{f"ate_rmse_m_{k}": float(np.sqrt(np.mean(e**2))) for k, e in errors.items()},
        **{f"final_error_m_{k}": float(e[-1]) for k, e in errors.items()},
        "rbpf_map_agreement": map_agreement(maps["rbpf"], maps["ground_truth"]),
        "odometry_map_agreement": map_agreement(maps["odometry"], maps["ground_truth"]),
        "rbpf_scans": int(rbpf.diagnostics()["scans"][0]),
        "rbpf_resamples": int(rbpf.diagnostics()["resamples"][0]),
        "rbpf_ms_per_step": 1e3 * seconds["rbpf"],
        "rbpf_memory_mb": rbpf.memory_bytes() / 2**20,
    }
    return {"metrics": metrics, "errors": errors, "n_eff": n_eff, "maps": maps, "plan": plan}


def write(result: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mapexplore.render import map_rgb

    out.mkdir(parents=True, exist_ok=True)
    t = np.arange(len(result["n_eff"])) * 0.2
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for name, e in result["errors"].items():
        ax.plot(t, e, label=name)
    ax.set_ylabel("position error (m)")
    ax.legend()
    ax.grid(alpha=0.3)
    bx.plot(t, result["n_eff"], c="C2")
    bx.set_ylabel("RBPF N_eff")
    bx.set_xlabel("time (s)")
    bx.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "pose_error.png", dpi=110)
    plt.close(fig)
    fig, axes = plt.subplots(1, 3, figsize=(12, 4))
    for ax, (name, m) in zip(axes, result["maps"].items(), strict=True):
        ax.imshow(map_rgb(m)[::-1])
        ax.set_title(name)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.tight_layout()
    fig.savefig(out / "maps.png", dpi=110)
    plt.close(fig)
    (out / "slam_compare.json").write_text(json.dumps(result["metrics"], indent=2))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m mapexplore.slam.compare", description=__doc__)
    parser.add_argument("--plan", default="apartment")
    parser.add_argument("--steps", type=int, default=600)
    parser.add_argument("--particles", type=int, default=80)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("runs/slam_compare"))
    args = parser.parse_args(argv)
    result = compare(
        args.plan, args.steps, args.seed, RBPFParams(particles=args.particles, seed=args.seed)
    )
    write(result, args.out)
    print(json.dumps(result["metrics"], indent=2))


if __name__ == "__main__":
    main()
