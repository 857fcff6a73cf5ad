from __future__ import annotations

import csv
import json
import subprocess
import sys

import pytest
from conftest import ROOT, run_app

from mapexplore.records import BASE_COLUMNS, TAIL_COLUMNS

REWARDS = ["baseline", "oracle", "infogain", "curiosity"]


def _train(tmp_path, *overrides):
    out = tmp_path / "run"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "mapexplore",
            "mode=train",
            "budget=smoke",
            "device=cpu",
            f"hydra.run.dir={out}",
            *overrides,
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


#: Each algorithm and each reward once by default; the rest of the grid with the slow tests.
QUICK = {("ddpg", "curiosity"), ("dqn", "baseline"), ("drqn", "infogain"), ("ddpg", "oracle")}


@pytest.mark.parametrize(
    ("algo", "reward"),
    [
        pytest.param(a, r, marks=() if (a, r) in QUICK else pytest.mark.slow)
        for a in ("ddpg", "dqn", "drqn")
        for r in REWARDS
    ],
)
def test_smoke_every_algo_and_reward(tmp_path, algo, reward):
    out = _train(tmp_path, f"algo={algo}", f"reward={reward}")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["algo"] == algo and summary["frames"] >= 400
    assert summary["eval_episodes"] == 2
    assert all(abs(v) < 1e6 for v in summary["final_losses"].values())
    for name in (
        "latest.pt",
        "best.pt",
        "eval_trajectories.csv",
        "best_eval_map.png",
        "best_eval_map.pgm",
        "best_eval_map.yaml",
        "best_eval_route.png",
        "best_eval.gif",
    ):
        assert (out / name).is_file(), name
    with open(out / "episodes.csv") as f:
        rows = list(csv.DictReader(f))
    header = list(rows[0])
    assert header[: len(BASE_COLUMNS)] == BASE_COLUMNS
    assert header[-len(TAIL_COLUMNS) :] == TAIL_COLUMNS
    assert "reward_map_completed" in header and "reward_crashed" in header
    phases = [r["phase"] for r in rows]
    assert phases.count("eval") == 2 + 2  # one periodic episode per 200 frames, + 2 final
    assert phases.count("train") >= 3
    for r in rows:
        assert 0.0 <= float(r["map_completeness"]) <= 1.0
        assert r["success"] in ("0", "1")
        assert int(r["actions"]) <= 100  # the smoke budget's T
        assert r["floorplan"] == "maze" and r["seed"] == "0"
        assert r["start"] == "entrance"  # the plan's training start
        total = sum(float(r[k]) for k in header if k.startswith("reward_"))
        assert float(r["reward"]) == pytest.approx(total, abs=1e-3)
    train = [int(r["episode"]) for r in rows if r["phase"] == "train"]
    assert train == list(range(len(train)))


def test_bad_mode_is_a_clear_error(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "mapexplore", "mode=fly", f"hydra.run.dir={tmp_path}"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    assert "mode='fly': must be one of train, eval, rollout" in proc.stderr + proc.stdout


def test_nan_loss_stops_with_a_message_and_a_checkpoint(tmp_path):
    # A reward term that pays NaN (a reward bug) makes the first critic loss NaN.
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "mapexplore",
            "mode=train",
            "budget=smoke",
            "device=cpu",
            "+reward.terms.time_penalty.weight=nan",
            f"hydra.run.dir={tmp_path}",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 2
    out = proc.stderr + proc.stdout
    assert "non-finite DDPG loss" in out and "latest.pt" in out
    assert "Traceback" not in proc.stderr
    import torch

    state = torch.load(tmp_path / "latest.pt", weights_only=False)
    params = state["agent"]["loss"]
    assert all(
        torch.isfinite(v).all()
        for k, v in params.items()
        if "value_network_params" in k and v.is_floating_point()
    )


def test_csv_logger_writes_scalars(tmp_path):
    out = _train(tmp_path, "logger=csv")
    scalars = out / "logs" / "scalars"
    for name in ("train/map_completeness", "loss/value", "loss/actor", "eval/map_completeness"):
        lines = (scalars / f"{name}.csv").read_text().strip().splitlines()
        assert len(lines) >= 1 and "," in lines[-1]


def test_wandb_logger_runs_offline(tmp_path, monkeypatch):
    import os

    env = {**os.environ, "WANDB_MODE": "offline", "WANDB_SILENT": "true"}
    out = tmp_path / "run"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "mapexplore",
            "mode=train",
            "budget=smoke",
            "device=cpu",
            "logger=wandb",
            f"hydra.run.dir={out}",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert list((out / "wandb").glob("offline-run-*"))


def test_config_typos_are_rejected(tmp_path):
    for override, message in (
        ("budget.frams=10", "Key 'frams' not in 'BudgetConfig'"),
        ("+algo.hiden=5", "unknown key algo.hiden; allowed keys: hidden"),
        ("algo=dqnn", "Could not find 'algo/dqnn' (the algo options: completion_tour, ddpg, ddpg"),
    ):
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "mapexplore",
                "mode=train",
                "budget=smoke",
                override,
                f"hydra.run.dir={tmp_path}",
            ],
            cwd=ROOT,
            capture_output=True,
            text=True,
        )
        assert proc.returncode != 0
        assert message in proc.stderr + proc.stdout
        assert "Traceback" not in proc.stderr and "_schema" not in proc.stderr


def test_discrete_actions_map_to_the_thesis_set():
    import torch

    from mapexplore.agents.dqn import DiscreteActions, action_table
    from mapexplore.envs.factory import make_base_env

    table = action_table(0.22, 1.4)
    expected = torch.tensor([[v, w] for v in (0.0, 0.22) for w in (-1.4, 0.0, 1.4)])
    torch.testing.assert_close(table, expected)
    env = make_base_env("maze", start="entrance")
    env.append_transform(DiscreteActions(table))
    assert env.action_spec.shape == (6,)
    td = env.reset()
    td["action"] = torch.nn.functional.one_hot(torch.tensor(4), 6)  # (0.22, 0): straight on
    for _ in range(5):
        td = env.step(td)["next"]
        td["action"] = torch.nn.functional.one_hot(torch.tensor(4), 6)
    assert td["true_pose"][0] > 1.15 and abs(td["true_pose"][1] - 1.2) < 1e-3


def test_ddpg_acts_in_a_unit_space_mapped_to_the_thesis_speeds():
    import torch

    from mapexplore.agents.ddpg import DDPGAgent, DDPGParams
    from mapexplore.envs.factory import make_base_env

    params = DDPGParams(hidden=32)
    env = DDPGAgent.prepare_env(make_base_env("maze", start="entrance"), params)
    space = env.action_spec.space
    torch.testing.assert_close(space.low, -torch.ones(2))
    torch.testing.assert_close(space.high, torch.ones(2))
    # the extremes of the unit space are the thesis's slowest and fastest forward speeds
    td = env.reset()
    for unit, speed in ((-1.0, 0.1), (1.0, 0.22)):
        env.reset()
        td["action"] = torch.tensor([unit, 0.0])
        for _ in range(10):
            td = env.step(td)["next"]
            td["action"] = torch.tensor([unit, 0.0])
        moved = float(td["true_pose"][0]) - 1.0  # 10 steps of 0.2 s, after the PID's rise
        assert speed * 2.0 * 0.8 < moved < speed * 2.0 * 1.05, (unit, moved)
    agent = DDPGAgent(6, env.action_spec, params, torch.device("cpu"))
    assert agent.noise.spec["action"].space.low.tolist() == [-1.0, -1.0]  # unit-space noise


def test_ddpg_networks_follow_the_thesis_layout_and_initialisation():
    import torch
    from torch import nn

    from mapexplore.agents.ddpg import ActorNet, CriticNet

    actor = ActorNet(86, -torch.ones(2), torch.ones(2), hidden=512)
    critic = CriticNet(86, hidden=512)
    for net in (actor, critic):
        dense = [m for m in net.modules() if isinstance(m, nn.Linear)]
        norms = [m for m in net.modules() if isinstance(m, nn.BatchNorm1d)]
        assert len(dense) == 4 and len(norms) == 3
        # dense weights and biases U(-1/512, 1/512); bias only where no batch norm follows
        for layer in dense:
            for p in layer.parameters():
                assert p.abs().max() <= 1 / 512
                assert p.numel() < 10 or p.std() > 1 / 512 / 3  # spread, not all zero
        assert [layer.bias is None for layer in dense] == [True, True, True, False]
        # batch norm keeps its own start: scale 1, shift 0
        for norm in norms:
            assert torch.all(norm.weight == 1) and torch.all(norm.bias == 0)
    assert critic.rest[0].in_features == 512 + 2  # the action joins at the second layer


def test_ddpg_preactivation_penalty_reads_the_actor_loss_pass():
    import copy

    import torch
    from tensordict import TensorDict
    from torchrl.data import Bounded

    from mapexplore.agents.ddpg import DDPGAgent, DDPGParams

    torch.manual_seed(0)
    params = DDPGParams(hidden=32, batch_size=8, preact_penalty=0.5)
    agent = DDPGAgent(6, Bounded(-1.0, 1.0, (2,)), params, torch.device("cpu"))
    n = 8
    batch = TensorDict(
        {
            "observation": torch.randn(n, 6),
            "action": torch.rand(n, 2) * 2 - 1,
            ("next", "observation"): torch.randn(n, 6),
            ("next", "reward"): torch.randn(n, 1),
            ("next", "done"): torch.zeros(n, 1, dtype=torch.bool),
            ("next", "terminated"): torch.zeros(n, 1, dtype=torch.bool),
        },
        [n],
    )
    # the same batch through a copy of the live actor, in training mode, before the update
    before = copy.deepcopy(agent.actor.module).train()
    expected = 0.5 * before.preactivation(batch["observation"]).pow(2).mean().item()
    tracked = [
        m.num_batches_tracked.item() for m in agent.actor.module.body if hasattr(m, "momentum")
    ]
    values = agent.update(batch)
    assert values["loss_preact"] == pytest.approx(expected, rel=1e-5)
    # one actor pass with gradient per update: batch norm counted this batch once
    after = [
        m.num_batches_tracked.item() for m in agent.actor.module.body if hasattr(m, "momentum")
    ]
    assert after == [t + 1 for t in tracked]
    assert agent.actor.module.last_preactivation is None  # not kept between updates
    # without the penalty (algo=ddpg_thesis) nothing is kept either
    plain = DDPGAgent(
        6, Bounded(-1.0, 1.0, (2,)), DDPGParams(hidden=32, preact_penalty=0.0), torch.device("cpu")
    )
    assert "loss_preact" not in plain.update(batch)
    assert plain.actor.module.last_preactivation is None


def _rows(out):
    with open(out / "episodes.csv") as f:
        return list(csv.DictReader(f))


def _timeless(rows):
    """Episode rows without their wall time, the one column two equal runs may differ in."""
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


def _episodes(out):
    return _timeless(_rows(out))


def test_resume_after_training_ended_only_tests_again(tmp_path):
    """A run killed after its last training batch (in its final test or its transfer
    evaluations) resumes into its tests: no frame is trained twice, no row or pose written
    twice, and the rows are those of the uninterrupted run."""
    args = ("eval.plans=[apartment2]", "eval.starts=all", "resume=true")
    out = _train(tmp_path, *args)
    first, poses = _rows(out), (out / "eval_trajectories.csv").read_text()
    summary = json.loads((out / "summary.json").read_text())
    (out / "summary.json").unlink()  # killed before the run finished
    _train(tmp_path, *args)
    again = json.loads((out / "summary.json").read_text())

    assert _timeless(_rows(out)) == _timeless(first)
    assert (out / "eval_trajectories.csv").read_text() == poses
    assert again["frames"] == summary["frames"]
    assert again["transfer"] == summary["transfer"]
    # the training time counts the training before the resume, not only this process's
    assert again["train_time_s"] >= 0.5 * summary["train_time_s"]


def test_training_stops_once_the_last_episodes_all_reach_c(tmp_path):
    """``+budget.stop_after_successes=N`` ends training at the first batch after which the
    last N training episodes all reached C (the thesis's stop at convergence); a resume of
    the stopped run only tests again."""
    # C = 0.3 of maze is reached within a few steps from the entrance: every episode succeeds
    args = ("episode.completeness_threshold=0.3", "+budget.stop_after_successes=3", "resume=true")
    out = _train(tmp_path, *args)
    summary = json.loads((out / "summary.json").read_text())
    train = [r for r in _rows(out) if r["phase"] == "train"]
    assert summary["stopped_at_convergence"] is True
    assert 3 <= len(train) and summary["frames"] < 400  # the smoke budget is 400 frames
    assert all(r["success"] == "1" for r in train[-3:])
    (out / "summary.json").unlink()  # killed in its final test
    _train(tmp_path, *args)
    again = json.loads((out / "summary.json").read_text())
    assert again["frames"] == summary["frames"] and again["stopped_at_convergence"] is True
    assert len([r for r in _rows(out) if r["phase"] == "train"]) == len(train)
    # without the key the same run trains its whole budget
    full = json.loads((_train(tmp_path / "full", args[0]) / "summary.json").read_text())
    assert full["frames"] >= 400 and full["stopped_at_convergence"] is False
    bad = run_app(
        "mode=train",
        "budget=smoke",
        f"hydra.run.dir={tmp_path / 'bad'}",
        "+budget.stop_after_successes=0",
    )
    assert bad.returncode != 0
    assert "budget.stop_after_successes=0: must be at least 1" in bad.stderr + bad.stdout
    assert "Traceback" not in bad.stderr


def test_checkpoint_of_another_layout_is_refused(tmp_path):
    import shutil

    from mapexplore.errors import TrainingError
    from mapexplore.policies import check_checkpoint

    state = {"algo": "ddpg", "obs_dim": 87}
    check_checkpoint(state, "ddpg", 87, tmp_path / "c.pt")  # a match passes
    with pytest.raises(TrainingError, match="87-dimensional observation; this run's is 42"):
        check_checkpoint(state, "ddpg", 42, tmp_path / "c.pt")
    # end to end: a DDPG checkpoint offered to a DQN run
    ddpg = _train(tmp_path / "a")
    other = tmp_path / "b"
    other.mkdir()
    shutil.copy(ddpg / "latest.pt", other / "latest.pt")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "mapexplore",
            "mode=train",
            "budget=smoke",
            "algo=dqn",
            "resume=true",
            f"hydra.run.dir={other}",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2  # the run there was trained with another algo
    assert "another config" in proc.stderr + proc.stdout
    assert "algo.name: 'dqn' here, 'ddpg' there" in proc.stderr + proc.stdout
    assert "Traceback" not in proc.stderr


def test_eval_a_checkpoint_on_a_plan_it_was_not_trained_on(tmp_path):
    trained = _train(tmp_path / "a", "algo=ddpg")
    out = tmp_path / "b"
    proc = run_app(
        "mode=eval",
        "budget=smoke",
        "env.floorplan=apartment",
        "eval.starts=[hallway,living]",
        "eval.repeats=2",
        f"checkpoint={trained / 'best.pt'}",
        f"hydra.run.dir={out}",
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = _rows(out)
    assert [r["phase"] for r in rows] == ["eval"] * 4
    assert {r["floorplan"] for r in rows} == {"apartment"}  # trained on maze
    assert [r["start"] for r in rows] == ["hallway", "living"] * 2  # starts cycled, repeated
    assert {r["end_reason"] for r in rows} <= {"success", "truncated"}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["algo"] == "ddpg" and summary["eval_episodes"] == 4
    with open(out / "eval_summary.csv") as f:
        table = list(csv.DictReader(f))
    assert [(t["start"], t["episodes"]) for t in table] == [("hallway", "2"), ("living", "2")]
    assert "hallway" in proc.stderr + proc.stdout  # the per-start table is printed
    missing = subprocess.run(
        [sys.executable, "-m", "mapexplore", "mode=eval", f"hydra.run.dir={tmp_path / 'c'}"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert missing.returncode == 2
    assert "mode=eval needs checkpoint=PATH" in missing.stderr + missing.stdout


@pytest.mark.slow
def test_reuse_training_gives_the_rows_of_a_job_that_trained_itself(tmp_path):
    """``reuse_training`` takes a finished run trained with the same config and evaluates
    only ``eval.plans``: every row equals what a job that trained itself writes."""
    transfer = ("eval.plans=[apartment2]", "eval.starts=all")
    source = _train(tmp_path / "source")  # trained and tested, no transfer
    whole = _train(tmp_path / "whole", *transfer)
    reused = _train(tmp_path / "reused", *transfer, f"reuse_training={tmp_path / 'source'}")
    summary = json.loads((reused / "summary.json").read_text())
    assert summary["reused_training"] == str(source)
    assert summary["transfer"] == json.loads((whole / "summary.json").read_text())["transfer"]

    assert any(r["floorplan"] == "apartment2" for r in _episodes(reused))
    assert _episodes(reused) == _episodes(whole)
    assert (reused / "latest.pt").is_file() and (reused / "best_eval_map.png").is_file()
    # reusing the reused run again (its transfer rows replaced) gives the same rows
    again = _train(tmp_path / "again", *transfer, f"reuse_training={reused}")
    assert _episodes(again) == _episodes(whole)
    for out in (reused, again):
        poses = (out / "eval_trajectories.csv").read_text()
        assert poses == (whole / "eval_trajectories.csv").read_text()
    # only a run trained with the same config is taken: another seed or reward is not
    from hydra import compose, initialize_config_dir

    from mapexplore.config import register_resolvers
    from mapexplore.jobs.train import find_reusable_run

    register_resolvers()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        same = compose("config", overrides=["budget=smoke", "eval.plans=[apartment2]"])
        assert find_reusable_run(same, source)[0] == source
        assert find_reusable_run(same, source, exclude=source)[0] is None  # not itself
        for extra in ("seed=1", "reward=oracle"):
            cfg = compose("config", overrides=["budget=smoke", extra])
            assert find_reusable_run(cfg, source)[0] is None, extra
    missing = run_app(
        "budget=smoke", f"reuse_training={tmp_path / 'nowhere'}", f"hydra.run.dir={tmp_path / 'x'}"
    )
    assert missing.returncode == 2
    assert "reuse_training=" in missing.stdout + missing.stderr
    assert "no such directory" in missing.stdout + missing.stderr


@pytest.mark.parametrize("algo", ["ddpg", pytest.param("drqn", marks=pytest.mark.slow)])
def test_same_seed_same_training_run(tmp_path, algo):
    """Two jobs of one config and seed write the same training and test episodes, learning
    updates included; another seed does not."""
    args = (f"algo={algo}", "budget.frames=1000", "threads=1")

    first = _episodes(_train(tmp_path / "a", *args))
    # episodes that ended long after the updates began (at the smoke budget's 100 frames)
    assert max(int(r["env_steps"]) for r in first if r["phase"] == "train") >= 800
    assert first == _episodes(_train(tmp_path / "b", *args))
    assert first != _episodes(_train(tmp_path / "c", *args, "seed=1"))


@pytest.mark.slow
def test_repeat_checks_a_recorded_run_on_this_machine(tmp_path):
    """``python -m mapexplore.repeat`` trains a recorded run again for its first training
    episodes and finds them equal to the record on the machine that made it; a record they
    differ from is named by episode and column."""
    from mapexplore.repeat import first_difference, train_rows

    args = ("budget=smoke", "device=cpu", "budget.frames=1000", "threads=1")
    record = _train(tmp_path / "record", *args[2:]) / "episodes.csv"
    out = tmp_path / "repeats.csv"
    cmd = [sys.executable, "-m", "mapexplore.repeat", str(record), "--episodes", "6"]
    done = subprocess.run(
        [*cmd, "--out", str(out), "--", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    verdict = json.loads(done.stdout.strip().splitlines()[-1])
    assert verdict["repeats"] is True and verdict["episodes"] == 6
    assert "torch kernels" in verdict["host"]
    with open(out, newline="") as f:
        assert [r["repeats"] for r in csv.DictReader(f)] == ["True"]
    expected = train_rows(record)[:6]
    assert int(expected[-1]["env_steps"]) > 100  # episodes after the updates began
    assert first_difference(expected, expected) is None
    changed = [dict(r) for r in expected]
    changed[4]["map_completeness"] = "0.5"
    changed[2]["wall_time_s"] = "0"  # not compared: two equal runs differ in it
    assert first_difference(expected, changed) == (4, "map_completeness")
    # a missing record is a clear error before any training
    missing = subprocess.run(
        [*cmd[:3], str(tmp_path / "none.csv"), "--", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert missing.returncode == 2 and "no such record" in missing.stderr
    # more episodes than the record holds, or none, are clear errors before any training
    for episodes, message in (("1000", "training episodes, not 1000"), ("0", "at least 1")):
        bad = subprocess.run(
            [*cmd[:4], "--episodes", episodes, "--", *args],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert bad.returncode == 2 and message in bad.stderr, bad.stderr[-2000:]


@pytest.mark.parametrize("algo", ["ddpg", "frontier", "wall_follower"])
def test_train_then_evaluate_transfer_in_one_job(tmp_path, algo):
    out = _train(tmp_path, f"algo={algo}", "eval.plans=[apartment2]", "eval.starts=all")
    rows = _rows(out)
    evals = [r for r in rows if r["phase"] == "eval"]
    final = [r for r in evals if r["floorplan"] == "maze"]
    transfer = [r for r in evals if r["floorplan"] == "apartment2"]
    assert len(final) >= 2 and {r["start"] for r in final} == {"entrance"}  # training start
    assert [r["start"] for r in transfer] == ["entry", "bedroom", "kitchen", "bathroom"]
    assert [int(r["episode"]) for r in evals] == list(range(len(evals)))  # one index sequence
    summary = json.loads((out / "summary.json").read_text())
    assert summary["transfer"]["apartment2"]["episodes"] == 4
    assert (out / "eval_summary.csv").is_file()
    if algo != "ddpg":  # scripted explorers: nothing trained, only tested
        assert not any(r["phase"] == "train" for r in rows) and summary["frames"] == 0
        assert summary["algo"] == algo


#: maze's start room (conf: mapexplore/floorplan/plans/maze.yaml): x < 2.0 m, y < 2.5 m
START_ROOM = (2.0, 2.5)


@pytest.mark.slow
def test_main_command_learns_to_leave_the_maze_start_room(tmp_path):
    """The README's main command (DDPG + curiosity on maze, budget=short, seed 0) learns:
    the final noise-free evaluation leaves the start room in most episodes and maps well
    beyond what the room shows (~0.28 of maze, where a policy that turns on the spot stays),
    well beyond what the noise-free test after the first 5k frames maps: the policy learnt
    it during training. (Noisy training episodes are no measure: with four envs the random
    warm-up episodes already map up to ~0.65 of maze.)"""
    out = tmp_path / "run"
    proc = run_app("logger=none", "eval.gif=none", f"hydra.run.dir={out}", timeout=1200)
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = _rows(out)
    final = [r for r in rows if r["phase"] == "eval" and r["eval_set"] == "final"]
    assert len(final) == 11
    with open(out / "eval_trajectories.csv") as f:
        points = list(csv.DictReader(f))
    left = {
        r["episode"]
        for r in points
        if float(r["x"]) > START_ROOM[0] or float(r["y"]) > START_ROOM[1]
    }
    share = sum(r["episode"] in left for r in final) / len(final)
    completeness = sum(float(r["map_completeness"]) for r in final) / len(final)
    assert share >= 0.5 and completeness > 0.5, (share, completeness)
    periodic = [r for r in rows if r["eval_set"] == "periodic"]
    start = min(int(r["env_steps"]) for r in periodic)
    early = [float(r["map_completeness"]) for r in periodic if int(r["env_steps"]) == start]
    assert completeness > sum(early) / len(early) + 0.1, (early, completeness)


@pytest.mark.parametrize("algo", ["drqn", "dqn"])
def test_epsilon_anneals_within_the_budget(algo):
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from mapexplore.agents import AGENTS
    from mapexplore.config import register_resolvers
    from mapexplore.envs.factory import build_dataclass

    register_resolvers()
    params_cls = AGENTS[algo][1]
    for budget in ("smoke", "short", "thesis"):
        with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
            cfg = compose("config", overrides=[f"algo={algo}", f"budget={budget}"])
        values = OmegaConf.to_container(cfg.algo, resolve=True)
        values.pop("name")
        params = build_dataclass(params_cls, values, "algo")
        # epsilon reaches its floor by half of the budget's frames at most
        assert 0 < params.eps_annealing_steps <= cfg.budget.frames / 2, budget
    # a budget file of one's own without the key keeps the schema's 100k schedule
    from mapexplore.config.schema import BudgetConfig

    assert BudgetConfig().exploration_frames == 100_000


def test_drqn_policy_carries_its_lstm_state_through_a_test_episode():
    """A test rollout feeds each step the LSTM state the previous step wrote, from zeros."""
    import torch
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from mapexplore.agents import AGENTS
    from mapexplore.config import register_resolvers
    from mapexplore.envs.factory import build_dataclass, make_env
    from mapexplore.policies import AgentSource

    register_resolvers()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=["algo=drqn", "budget=smoke"])
    values = OmegaConf.to_container(cfg.algo, resolve=True)
    values.pop("name")
    agent_cls, params_cls = AGENTS["drqn"]
    params = build_dataclass(params_cls, values, "algo")
    probe = agent_cls.prepare_env(make_env(cfg, seed=0), params)
    obs_dim = probe.observation_spec["observation"].shape[-1]
    agent = agent_cls(obs_dim, probe.action_spec, params, torch.device("cpu"))
    agent.eval_policy.eval()
    # the env and policy every test episode uses (final, periodic and transfer tests)
    env, policy = AgentSource(agent_cls, params, agent, obs_dim, "test").make(cfg, seed=0)
    with torch.no_grad():
        traj = env.rollout(6, policy)
    h, h_next = traj.get("recurrent_state_h"), traj.get(("next", "recurrent_state_h"))
    assert traj.get("is_init").flatten().tolist() == [True] + [False] * 5
    assert h[0].abs().max() == 0  # the episode starts from a zero state
    assert (h_next.flatten(1).norm(dim=1) > 0).all()  # every step writes a new one
    torch.testing.assert_close(h[1:], h_next[:-1], rtol=0, atol=0)  # and the next reads it
