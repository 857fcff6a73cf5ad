"""The unseen-plans benchmark: its plan sets, T rule, noisy sensing, smoke sweep and leaderboard."""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd
import pytest
import yaml
from conftest import run_app
from hydra import compose, initialize_config_dir

from mapexplore.__main__ import CONFIG_PATH


def cfg(*overrides):
    with initialize_config_dir(config_dir=CONFIG_PATH, version_base="1.3"):
        return compose("config", overrides=list(overrides))


def test_a_generated_plan_set_and_t_from_the_free_area():
    from mapexplore.evaluation import MIN_EPISODE_STEPS, episode_steps, eval_plans
    from mapexplore.floorplan import load_floorplan

    c = cfg("eval.generated_family=dungeon", "eval.generated_count=3", "eval.plans=[maze]",
            "eval.steps_per_m2=10")  # fmt: skip
    assert eval_plans(c) == [
        "maze",
        "gen:dungeon/test/0",
        "gen:dungeon/test/1",
        "gen:dungeon/test/2",
    ]
    plan = load_floorplan("gen:dungeon/test/1")
    assert episode_steps(c, plan) == max(MIN_EPISODE_STEPS, math.ceil(10 * plan.free_area_m2))


def test_noisy_sensing_makes_two_test_episodes_differ():
    from mapexplore.evaluation import evaluate_on
    from mapexplore.policies import FrontierSource  # a deterministic policy

    c = cfg("algo=frontier", "env.lidar.noise_std=0.015", "eval.repeats=2", "eval.gif=none",
            "budget.max_steps=80")  # fmt: skip
    episodes = evaluate_on(c, FrontierSource(), eval_set="final").episodes
    assert len(episodes) == 2
    assert (episodes[0].poses.shape != episodes[1].poses.shape) or (
        abs(episodes[0].poses - episodes[1].poses).max() > 1e-6
    )
    quiet = cfg("algo=frontier", "eval.repeats=2", "eval.gif=none", "budget.max_steps=80")
    same = evaluate_on(quiet, FrontierSource(), eval_set="final").episodes
    assert (same[0].poses == same[1].poses).all()  # without noise, one episode twice


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("unseen") / "sweep"
    proc = run_app("+experiment=unseen_plans_smoke", f"hydra.sweep.dir={out}", "-m", timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


@pytest.mark.slow  # CI runs it with the slow tests
def test_the_benchmark_smoke_sweep_and_its_leaderboard(smoke, tmp_path):
    from mapexplore.analysis.leaderboard import REFERENCE, write

    table = write(smoke, tmp_path)
    assert set(table.entrant) == {"nearest_frontier", "frontier", "wall_follower"}
    assert set(table.family) == {"rooms", "dungeon"} and (table.plans == 3).all()
    ref = table[table.entrant == REFERENCE]
    assert (ref.success_rate == 1.0).all() and ref.path_ratio.isna().all()
    utility = table[table.entrant == "frontier"]
    assert (utility.paired_plans == 3).all()
    assert (utility.ratio_ci_low <= utility.path_ratio).all()
    assert (utility.path_ratio <= utility.ratio_ci_high).all()
    fails = pd.read_csv(tmp_path / "failures.csv")
    assert set(fails.entrant) <= {"wall_follower"}  # the floor is the one that fails
    for name in ("leaderboard.md", "coverage_rooms.png", "worst_wall_follower_dungeon.png"):
        assert (tmp_path / name).is_file(), name
    said = (tmp_path / "findings.md").read_text()
    assert "`nearest_frontier` reaches C on 3 of 3 `dungeon` plans; 3 of 3 `rooms` plans" in said
    assert "The frontier entrants' failures: 0." in said


@pytest.mark.slow  # CI runs it with the slow tests
def test_the_analysis_notebook_has_the_leaderboard(smoke, tmp_path):
    from mapexplore.analysis.__main__ import run_notebook
    from mapexplore.analysis.leaderboard import find_sweeps

    assert find_sweeps(smoke.parent) == [smoke]
    run_notebook([smoke], tmp_path)
    board = pd.read_csv(tmp_path / "unseen_plans" / "leaderboard.csv")
    assert set(board.entrant) == {"nearest_frontier", "frontier", "wall_follower"}
    assert (tmp_path / "unseen_plans" / "coverage_dungeon.png").is_file()


def test_a_test_on_plans_drawn_per_episode():
    """On a many-plan source each episode draws its plan, named in its result; a start name
    (the plans' starts differ) is a clear error."""
    from mapexplore.errors import ConfigError
    from mapexplore.evaluation import evaluate_on
    from mapexplore.policies import FrontierSource

    c = cfg("algo=frontier", "env.floorplan=gen:rooms/val", "eval.repeats=2", "eval.gif=none",
            "budget.max_steps=30")  # fmt: skip
    result = evaluate_on(c, FrontierSource(), eval_set="final")
    names = [ep.plan.name for ep in result.episodes]
    assert len(names) == 2 and all(n.startswith("rooms-val-") for n in names)
    assert names[0] != names[1]
    with pytest.raises(ConfigError, match=r"eval\.starts: 'hallway' on plans drawn per episode"):
        evaluate_on(cfg("env.floorplan=gen:rooms/val", "eval.starts=hallway"), FrontierSource())


@pytest.mark.parametrize("board", ["unseen_plans", "builtin_plans", "unseen_plans_range2"])
def test_each_committed_board_is_what_its_episodes_give(board):
    from mapexplore.analysis.leaderboard import leaderboard, load

    folder = Path(__file__).parents[1] / "analysis" / "results" / board
    table = leaderboard(load(folder))
    pd.testing.assert_frame_equal(table, pd.read_csv(folder / "leaderboard.csv"), check_dtype=False)
    if board == "unseen_plans_range2":  # a board that records its protocol: one, a 2 m lidar
        (protocol,) = set(pd.read_csv(folder / "episodes.csv")["protocol"])
        assert protocol.startswith("lidar 2 m, noise 0.015 m, slam ground_truth, T 25 steps/m²")


def _job(sweep: Path, name: str, algo: str, lengths: list[float], checkpoint: str | None = None,
         max_range: float = 3.5, family: str = "rooms", seed: int = 0):  # fmt: skip
    """A benchmark job on three maze starts: paths ``lengths`` (None: C not reached)."""
    job = sweep / name
    (job / ".hydra").mkdir(parents=True)
    config = {
        "checkpoint": checkpoint,
        "env": {"lidar": {"max_range": max_range, "noise_std": 0.015}},
        "eval": {"generated_family": family, "steps_per_m2": 25},
        "study": "unseen_plans",
        "seed": seed,
    }
    (job / ".hydra" / "config.yaml").write_text(yaml.safe_dump(config))
    choices = {"hydra": {"runtime": {"choices": {"algo": algo}}}}
    (job / ".hydra" / "hydra.yaml").write_text(yaml.safe_dump(choices))
    rows, poses = [], []
    for i, length in enumerate(lengths):
        done = length is not None
        drive, mapped = length or 9.0, 0.94 if done else 0.5
        rows.append({"phase": "eval", "episode": i, "floorplan": "maze", "start": f"s{i}",
                     "success": int(done), "trajectory_length_m": drive, "actions": 100,
                     "map_completeness": mapped, "crash_steps": 0, "pose_error_m": 0.0,
                     "end_reason": "success" if done else "timeout"})  # fmt: skip
        for k in range(4):  # a straight drive of the episode's length
            poses.append({"floorplan": "maze", "episode": i, "x": k * drive / 3, "y": 0.0,
                          "map_completeness": mapped * k / 3})  # fmt: skip
    pd.DataFrame(rows).to_csv(job / "episodes.csv", index=False)
    pd.DataFrame(poses).to_csv(job / "eval_trajectories.csv", index=False)


def test_a_board_refuses_episodes_of_two_protocols(tmp_path, capsys):
    """Ratios across two sensors (or T, C, SLAM, starts) mean nothing: a sweep of another
    protocol does not join a board; a board that predates the record joins with a notice."""
    from mapexplore.analysis.leaderboard import load, write
    from mapexplore.errors import NoRunsError

    wide, short = tmp_path / "wide", tmp_path / "short"
    _job(wide, "a", "nearest_frontier", [10.0, 12.0, 8.0])
    _job(short, "b", "goal_dqn", [9.0, 11.0, 8.0], checkpoint="/w/r2.pt", max_range=2.0)
    board = tmp_path / "board"
    write(wide, board)
    protocol = pd.read_csv(board / "episodes.csv")["protocol"]
    assert set(protocol) == {"lidar 3.5 m, noise 0.015 m, slam ?, T 25 steps/m², C None, "
                             "None split, starts None xNone"}  # fmt: skip
    with pytest.raises(NoRunsError, match=r"two protocols.*short: lidar 2 m.*board: lidar 3\.5 m"):
        load(short, board)
    old = pd.read_csv(board / "episodes.csv").drop(columns="protocol")
    old.to_csv(board / "episodes.csv", index=False)
    _job(tmp_path / "more", "c", "frontier", [9.5, 12.0, 8.0])
    assert set(load(tmp_path / "more", board)["entrant"]) == {"nearest_frontier", "frontier"}
    assert "do not record their protocol; taken to be that of the others" in capsys.readouterr().err


def test_a_board_of_an_entrant_on_one_family_only(tmp_path):
    """An entrant whose other family is still running is on the board for the one it ran."""
    from mapexplore.analysis.leaderboard import write

    sweep = tmp_path / "sweep"
    _job(sweep, "a", "nearest_frontier", [10.0, 12.0, 8.0])
    _job(sweep, "b", "nearest_frontier", [10.0, 12.0, 8.0], family="dungeon")
    _job(sweep, "c", "frontier", [9.0, 12.0, 8.0])
    table = write(sweep, tmp_path / "board").set_index(["family", "entrant"])
    assert table.loc[("rooms", "frontier"), "path_ratio"] == pytest.approx(29 / 30)
    assert ("dungeon", "frontier") not in table.index
    assert (tmp_path / "board" / "worst_frontier_rooms.png").is_file()
    assert not (tmp_path / "board" / "worst_frontier_dungeon.png").exists()


def test_an_entrant_under_another_noise_seed_is_a_row_of_its_own(tmp_path):
    """The reference run again with other noise (``seed=1``) is scored against seed 0's."""
    from mapexplore.analysis.leaderboard import ratios, write

    sweep = tmp_path / "sweep"
    _job(sweep, "a", "nearest_frontier", [10.0, 12.0, 8.0])
    _job(sweep, "b", "nearest_frontier", [11.0, 12.0, 10.0], seed=1)
    _job(sweep, "c", "frontier", [9.0, 12.0, 8.0])
    board = write(sweep, tmp_path / "board")
    table = board.set_index("entrant")
    assert set(table.index) == {"nearest_frontier", "nearest_frontier@seed1", "frontier"}
    assert table.loc["nearest_frontier@seed1", "path_ratio"] == pytest.approx(33 / 30)
    assert table.loc["nearest_frontier@seed1", "paired_plans"] == 3
    # the ratio figure: shortest first, the reference itself (no ratio) not drawn
    assert (tmp_path / "board" / "ratios_rooms.png").is_file()
    assert (tmp_path / "board" / "worst_frontier_rooms.png").is_file()
    assert not list((tmp_path / "board").glob("worst_*@*"))  # no sheet of another draw
    assert ratios(board, "rooms", tmp_path) == ["frontier", "nearest_frontier@seed1"]
    assert ratios(board, "dungeon", tmp_path) == []
    # another entrant under seed 1 is scored against the reference under seed 1
    _job(sweep, "d", "frontier", [11.0, 12.0, 9.0], seed=1)
    table = write(sweep, tmp_path / "board").set_index("entrant")
    assert table.loc["frontier@seed1", "path_ratio"] == pytest.approx(32 / 33)
    assert table.loc["frontier", "path_ratio"] == pytest.approx(29 / 30)
    findings = (tmp_path / "board" / "findings.md").read_text()
    assert "(path ratio to `nearest_frontier@seed1` 0.970" in findings
    assert "The noise floor on `rooms`: `nearest_frontier` under 1 other noise seed gives " \
           "ratios 1.100 to 1.100; a ratio within 10.0% of 1" in findings  # fmt: skip


def test_a_board_grows_by_a_sweep_and_keeps_its_entrants(tmp_path):
    from mapexplore.analysis.leaderboard import main, write
    from mapexplore.errors import NoRunsError

    first, second = tmp_path / "first", tmp_path / "second"
    _job(first, "a", "nearest_frontier", [10.0, 12.0, 8.0])
    _job(first, "b", "wall_follower", [20.0, None, 16.0])
    _job(second, "c", "goal_dqn", [9.0, 12.0, 8.0], checkpoint="/w/goal_dqn_rooms_s0.pt")
    _job(second, "d", "wall_follower", [15.0, 18.0, None])  # replaces the first sweep's
    _job(second, "e", "frontier", [1.0])  # still running: not on the board
    (second / "e" / "job_status.json").write_text('{"status": "running"}')
    board = tmp_path / "board"
    write(first, board)
    assert (board / "episodes.csv").is_file() and (board / "coverage_rooms.csv").is_file()
    main([str(second), str(board), "--out", str(board)])  # the board grows in place

    table = pd.read_csv(board / "leaderboard.csv").set_index("entrant")
    assert set(table.index) == {"nearest_frontier", "wall_follower", "checkpoint:goal_dqn_rooms_s0"}
    assert table.loc["checkpoint:goal_dqn_rooms_s0", "path_ratio"] == pytest.approx(29 / 30)
    assert table.loc["wall_follower", "path_ratio"] == pytest.approx(33 / 22)  # the new rows
    assert table.loc["nearest_frontier", "plans"] == 3
    lines = pd.read_csv(board / "coverage_rooms.csv")
    kept = lines[lines.entrant == "nearest_frontier"]  # carried from the first build
    assert kept.plans.iloc[0] == 3 and kept.completeness.max() == pytest.approx(0.94)
    walls = lines[lines.entrant == "wall_follower"]
    assert walls.distance_m.max() == pytest.approx(18.0)  # the second sweep's longest drive
    assert len(pd.read_csv(board / "episodes.csv")) == 9
    with pytest.raises(NoRunsError, match="in another sweep too"):
        write([second, second], tmp_path / "twice")
    with pytest.raises(SystemExit, match="not a leaderboard folder"):
        main([str(tmp_path / "nowhere"), "--out", str(tmp_path / "x")])
