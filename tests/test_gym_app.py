from __future__ import annotations

import json
import os
import subprocess
import sys

import gymnasium
import numpy as np
import pytest
import torch
from conftest import ROOT
from gymnasium.utils.env_checker import check_env

import mapexplore  # noqa: F401  (registers the Gymnasium id)
from mapexplore.host import DIRTY, commit, cpu_fields, describe
from mapexplore.render import render_frame, save_animation


def test_gymnasium_env_checker():
    env = gymnasium.make("mapexplore/Explore-v0", floorplan="maze", render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=False)
    obs, _info = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3


def test_gymnasium_same_seed_same_episode():
    def run(seed):
        env = gymnasium.make("mapexplore/Explore-v0", floorplan="maze")
        env.action_space.seed(seed)
        obs, _ = env.reset(seed=seed)
        out = [obs["scan"]]
        for _ in range(20):
            obs, _r, _term, _trunc, _info = env.step(env.action_space.sample())
            out.append(obs["scan"])
        return np.stack(out)

    np.testing.assert_array_equal(run(5), run(5))


def test_gymnasium_reward_is_completeness_gain():
    env = gymnasium.make("mapexplore/Explore-v0", floorplan="maze")
    obs, _ = env.reset(seed=0)
    c0, total = float(obs["map_completeness"][0]), 0.0
    for _ in range(30):
        obs, r, *_ = env.step(np.array([0.2, 0.4], np.float32))
        total += r
    assert total == pytest.approx(float(obs["map_completeness"][0]) - c0, abs=1e-6)
    assert total > 0


def test_render_frame_and_gif(tmp_path, maze):
    t = np.full(maze.grid.shape, -1, np.int8)
    frame = render_frame(maze, t, np.array([1.0, 1.2, 0.0]), np.full(720, 1.0), [[1, 1], [1, 1.2]])
    assert frame.dtype == np.uint8 and frame.shape[2] == 3
    path = save_animation([frame, frame[:, ::-1].copy()], tmp_path / "a.gif")
    from PIL import Image

    with Image.open(path) as im:
        assert im.n_frames == 2
    with pytest.raises(ValueError, match=r"use \.gif or \.mp4"):
        save_animation([frame], tmp_path / "a.avi")


def _app(*overrides, cwd=ROOT):
    return subprocess.run(
        [sys.executable, "-m", "mapexplore", *overrides],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_main_job_writes_outputs(tmp_path):
    out = tmp_path / "run"
    proc = _app("mode=rollout", "rollout.steps=40", "rollout.frame_every=5", f"hydra.run.dir={out}")
    assert proc.returncode == 0, proc.stderr[-2000:]
    for name in (
        "map.png",
        "map.pgm",
        "map.yaml",
        "episode.gif",
        "trajectory.csv",
        "summary.json",
        ".hydra/config.yaml",
    ):
        assert (out / name).is_file(), name
    summary = json.loads((out / "summary.json").read_text())
    assert summary["floorplan"] == "maze" and summary["steps"] == 40
    assert 0.1 < summary["map_completeness"] <= 1.0
    assert summary["trajectory_length_m"] > 0.3


def test_main_job_bad_floorplan_is_a_clear_error(tmp_path):
    proc = _app("env.floorplan=/nonexistent/plan.yaml", f"hydra.run.dir={tmp_path}")
    assert proc.returncode == 2
    assert "no such floor plan file" in proc.stderr + proc.stdout
    assert "Traceback" not in proc.stderr


def test_main_job_bad_key_is_a_clear_error(tmp_path):
    proc = _app("env.lidar.max_range=0.1", f"hydra.run.dir={tmp_path}")
    assert proc.returncode == 2
    assert "bad value in env.lidar" in proc.stderr + proc.stdout


def test_an_unknown_best_test_rule_is_a_clear_error(tmp_path):
    proc = _app("train.best_by=fast", f"hydra.run.dir={tmp_path / 'run'}")
    text = proc.stderr + proc.stdout
    assert proc.returncode == 2 and "Traceback" not in text
    assert "train.best_by='fast': must be one of completeness, path" in text
    assert not (tmp_path / "run").exists()


def test_a_path_with_an_equals_sign_is_quoted_for_hydra():
    """A sweep job's folder (``seed=0``) in a path, as Hydra's grammar needs it; values with
    grammar of their own (sweeps, quotes, lists) pass as they are."""
    from mapexplore.__main__ import _quote_paths

    args = ["checkpoint=runs/x/seed=0/latest.pt", "seed=0,1", "a='b=c'", "env.floorplan=maze",
            "hydra.sweeper.params.seed=[0,1]", "-m"]  # fmt: skip
    assert _quote_paths(args) == ["checkpoint='runs/x/seed=0/latest.pt'", *args[1:]]


def test_paired_ratio_cancels_drift_between_pairs():
    from mapexplore.benchmark import paired_ratio

    # the machine's speed halves every other pair; each pair shares its speed
    speed = iter([1.0, 1.0, 0.5, 0.5] * 10)
    got = paired_ratio(lambda: 3.0 * next(speed), lambda: 2.0 * next(speed), rounds=20)
    assert got == {"ratio": 1.5, "q1": 1.5, "q3": 1.5}


def test_cycled_ratio_is_the_harmonic_mean_of_the_plans_and_cancels_drift():
    from mapexplore.benchmark import cycled_ratio

    # three plans of different speeds; the machine's speed halves every other cycle (of
    # three pairs, six windows)
    speed = iter(([1.0] * 6 + [0.5] * 6) * 5)
    bottoms = [lambda r=r: r * next(speed) for r in (1.0, 2.0, 4.0)]
    got = cycled_ratio(lambda: 2.0 * next(speed), bottoms, cycles=10)
    harmonic = 3 / (1 / 1.0 + 1 / 2.0 + 1 / 4.0)
    assert got["ratio"] == round(2.0 / harmonic, 3) == got["q1"] == got["q3"]


def test_benchmark_prints_json_line():
    proc = subprocess.run(
        [sys.executable, "-m", "mapexplore.benchmark", "--steps", "60", "--repeat", "1"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    for key in ("steps_per_s_1", "robot_steps_per_s_16", "serial_robot_steps_per_s_16",
                "robot_steps_per_s_64", "train_env_steps_per_s_1",
                "train_env_robot_steps_per_s_16", "train_env_robot_steps_per_s_64",
                "mixed_plans_robot_steps_per_s_16", "mixed_plans_robot_steps_per_s_64",
                "one_plan_robot_steps_per_s_16", "mixed_plans_ratio_64"):  # fmt: skip
        assert result[key] > 0, key
    assert set(result["us_per_robot_step"]) == {"physics", "lidar", "mapping"}
    assert result["generate_ms_per_plan_rooms"] > 0 and result["generate_ms_per_plan_dungeon"] > 0
    # the training env is the simulator with mapping plus transforms: slower, never faster
    assert 0 < result["train_env_ratio_1"] < 1.5 and 0 < result["train_env_ratio_16"] < 1.5
    ratios = ("train_env_ratio_1", "train_env_ratio_16", "mixed_plans_ratio_16",
              "robot_steps_ratio_64_to_16", "train_env_robot_steps_ratio_64_to_16")  # fmt: skip
    for key in ratios:
        q1, q3 = result[f"{key}_quartiles"]
        assert q1 <= result[key] <= q3, key
    assert {"MappingTransform", "EpisodeStep"} == set(result["us_per_env_step_transforms_1"])
    stages = {"episode_rules", "features", "reward", "metrics", "write", "torchrl_bookkeeping"}
    assert set(result["us_per_env_step_stages_16"]) == stages
    assert all(result["us_per_env_step_stages_1"][k] > 0 for k in stages - {"torchrl_bookkeeping"})
    assert f" cores, torch {torch.__version__}" in result["machine"]
    assert "torch kernels" in result["machine"]


CPUINFO = """processor\t: 0
vendor_id\t: AuthenticAMD
cpu family\t: 25
model\t\t: 1
model name\t: AMD EPYC 7B13

processor\t: 1
cpu family\t: 26
model\t\t: 2
model name\t: AMD EPYC
"""


def test_host_line_names_the_cpu_kind_and_torch_kernels(tmp_path):
    """Two CPUs of one name but other generations get other host lines: a run's floats can
    differ between them."""
    fields = cpu_fields(CPUINFO)  # the first processor's block only
    assert (fields["model name"], fields["cpu family"], fields["model"]) == (
        "AMD EPYC 7B13",
        "25",
        "1",
    )
    path = tmp_path / "cpuinfo"
    path.write_text(CPUINFO)
    kernels = torch.backends.cpu.get_cpu_capability()
    cores = os.cpu_count()
    assert describe(path) == (
        f"AMD EPYC 7B13 (family 25, model 1, torch kernels {kernels}), {cores} cores, "
        f"torch {torch.__version__}"
    )
    path.write_text(CPUINFO.replace("model\t\t: 1", "model\t\t: 17"))
    assert "(family 25, model 17, " in describe(path)
    line = describe(tmp_path / "none")  # no /proc/cpuinfo (macOS, Windows): no numbers
    assert line.endswith(f"(torch kernels {kernels}), {cores} cores, torch {torch.__version__}")


def test_commit_names_uncommitted_code_but_not_results(tmp_path):
    """The commit the results scripts record: a changed file marks it, a file written under
    ``analysis/results`` (what the script itself has just made) does not."""
    repo = tmp_path / "repo"
    (repo / "analysis" / "results").mkdir(parents=True)
    (repo / "code.py").write_text("a = 1\n")
    (repo / "analysis" / "results" / "runs.csv").write_text("seed\n0\n")

    def git(*args):
        subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True)

    git("init", "-q")
    git("add", ".")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "x")
    head = subprocess.run(
        ["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    assert commit(repo) == head
    (repo / "analysis" / "results" / "runs.csv").write_text("seed\n1\n")
    assert commit(repo) == head
    (repo / "code.py").write_text("a = 2\n")
    assert commit(repo) == head + DIRTY
    (tmp_path / "plain").mkdir()
    assert commit(tmp_path / "plain") == ""  # not a checkout


def test_mp4(tmp_path, maze):
    pytest.importorskip("imageio_ffmpeg")
    t = np.full(maze.grid.shape, -1, np.int8)
    frames = [render_frame(maze, t, np.array([1.0, 1.2, a])) for a in np.linspace(0, 3, 6)]
    path = save_animation(frames, tmp_path / "a.mp4", fps=5)
    import imageio.v2 as imageio

    with imageio.get_reader(path) as reader:
        assert sum(1 for _ in reader) == 6


@pytest.mark.slow
def test_benchmark_training_figures():
    proc = subprocess.run(
        [sys.executable, "-m", "mapexplore.benchmark", "--train-only", "--train-frames", "1200"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["ddpg_updates_per_s"] > 0 and result["train_frames"] >= 1200
    assert result["train_wall_s_per_10k_frames"] > 0
