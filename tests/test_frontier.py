"""Frontier explorer: detection, planning, blacklisting, and evaluation on every plan."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
import yaml
from conftest import write_pgm
from hydra import compose, initialize_config_dir

from mapexplore.agents.frontier import (
    FrontierExplorer,
    FrontierParams,
    find_frontiers,
    frontier_mask,
    traversal_costs,
)
from mapexplore.floorplan.model import GridSpec
from mapexplore.slam.grid import FREE, OCCUPIED, UNKNOWN

from conftest import ROOT  # isort: skip


def cfg(*overrides):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose("config", overrides=list(overrides))


def _grid(h, w, res=0.05):
    return GridSpec(origin_x=0.0, origin_y=0.0, width=w, height=h, resolution=res)


def test_frontier_cells_and_regions_on_a_hand_made_grid():
    t = np.full((10, 12), UNKNOWN, dtype=np.int8)
    t[2:8, 2:6] = FREE  # a free block in unknown space
    t[2:8, 6] = OCCUPIED  # its east side is a wall
    mask = frontier_mask(t)
    expected = np.zeros_like(mask)
    expected[2:8, 2:6] = True
    expected[3:7, 3:6] = False  # interior cells have no unknown 4-neighbour
    assert (mask == expected).all()
    # the west, north and south edges touch unknown; the east column touches only the wall
    # and the top/bottom rows: one 8-connected region of 4 + 4 + 4 + 2 cells... counted:
    regions = find_frontiers(t, 0.05, min_size=0.0)
    assert len(regions) == 1 and len(regions[0].rows) == int(expected.sum())
    assert regions[0].size_m == pytest.approx(expected.sum() * 0.05)
    # two separate openings give two regions; the small one is filtered by min_size
    t2 = np.full((10, 20), OCCUPIED, dtype=np.int8)
    t2[1:9, 1:19] = FREE
    t2[0, 3:9] = UNKNOWN  # a 6-cell gap in the north wall
    t2[9, 15:17] = UNKNOWN  # a 2-cell gap in the south wall
    sizes = sorted(len(r.rows) for r in find_frontiers(t2, 0.05, min_size=0.0))
    assert sizes == [2, 6]
    big = find_frontiers(t2, 0.05, min_size=0.2)
    assert [len(r.rows) for r in big] == [6]


def test_planner_path_keeps_out_of_inflated_walls():
    # a 3 x 2 m room split by a wall with a 0.6 m door; the frontier is behind the wall
    h, w = 40, 60
    t = np.full((h, w), FREE, dtype=np.int8)
    t[0, :] = t[-1, :] = OCCUPIED
    t[:, 0] = t[:, -1] = OCCUPIED
    t[:, 30] = OCCUPIED
    t[14:26, 30] = FREE  # door rows 14..25 (0.6 m)
    t[1:-1, 50:59] = UNKNOWN  # the far end is unseen
    grid = _grid(h, w)
    ex = FrontierExplorer(grid, robot_radius=0.105, max_linear=0.22, max_angular=2.84)
    plan = ex.plan(t, np.array([0.5, 1.0, 0.0]))
    assert plan is not None
    _, dist = traversal_costs(t, 0.05, 0.105 + ex.params.inflation_margin, 0.35, 6.0)
    cols = ((plan.path[:, 0]) / 0.05).astype(int)
    rows = ((plan.path[:, 1]) / 0.05).astype(int)
    far = np.hypot(plan.path[:, 0] - 0.5, plan.path[:, 1] - 1.0) > 0.3  # off the start disc
    assert (dist[rows[far], cols[far]] >= 0.105 + ex.params.inflation_margin).all()
    assert (cols > 30).any() and (t[rows, cols] != OCCUPIED).all()  # through the door
    # the goal is a frontier cell on the far side
    assert frontier_mask(t)[plan.goal] and plan.goal[1] > 30
    # closing the door leaves no reachable frontier
    t[14:26, 30] = OCCUPIED
    assert ex.plan(t, np.array([0.5, 1.0, 0.0])) is None


def test_goal_without_progress_is_blacklisted_then_exploration_ends():
    h, w = 30, 30
    t = np.full((h, w), OCCUPIED, dtype=np.int8)
    t[1:-1, 1:-1] = FREE
    t[10:20, -1] = UNKNOWN  # one opening in the east wall
    params = FrontierParams(progress_timeout=10, planner_every=3)
    ex = FrontierExplorer(_grid(h, w), 0.105, 0.22, 2.84, params)
    pose = np.array([0.4, 0.75, 0.0])  # the robot never moves: no progress
    steps = 0
    while not ex.finished and steps < 100:
        ex.control(t, pose)
        steps += 1
    assert ex.finished
    assert len(ex.blacklist) >= 1
    bx, by = ex.blacklist[0]
    assert bx > 1.2 and 0.5 <= by <= 1.0  # the blacklisted goal is at the opening
    assert steps > params.progress_timeout  # not before the timeout
    assert (ex.control(t, pose) == 0).all()


def test_fully_known_map_has_no_frontier():
    t = np.full((20, 20), OCCUPIED, dtype=np.int8)
    t[1:-1, 1:-1] = FREE
    ex = FrontierExplorer(_grid(20, 20), 0.105, 0.22, 2.84)
    action = ex.control(t, np.array([0.5, 0.5, 0.0]))
    assert ex.finished and (action == 0).all()


def test_pursuit_turns_on_the_spot_then_drives_within_limits():
    ex = FrontierExplorer(_grid(10, 10), 0.105, 0.22, 2.84)
    path = np.array([[0.0, 0.0], [-0.5, 0.0], [-1.0, 0.0]])  # straight behind the robot
    v, w = ex._pursue(path, 0.0, 0.0, 0.0)
    assert v == 0 and abs(w) == pytest.approx(2.84)
    v, w = ex._pursue(path, 0.0, 0.0, math.pi - 0.1)  # almost facing it
    assert 0 < v <= 0.22 and abs(w) <= 2.84


def _evaluate(tmp_path, *overrides):
    from mapexplore.jobs.evaluate import evaluate_run

    c = cfg("mode=eval", "algo=frontier", "budget.max_steps=1000", "eval.gif=none", *overrides)
    summary = evaluate_run(c, tmp_path)
    with open(tmp_path / "episodes.csv") as f:
        return summary, list(csv.DictReader(f))


def test_frontier_maps_every_builtin_plan_from_every_start(tmp_path):
    summary, rows = _evaluate(
        tmp_path, "eval.plans=[maze,apartment,apartment2]", "eval.starts=all", "eval.repeats=1"
    )
    assert len(rows) == 12 and summary["eval_episodes"] == 12
    for r in rows:
        assert float(r["map_completeness"]) >= 0.93, r
        assert r["end_reason"] == "success" and int(r["actions"]) <= 1000
        assert float(r["trajectory_length_m"]) > 1.0
    # the curiosity bonus's scale: mapping maze from the training start earns about what the
    # thesis's agent did (maze test reward 257.9 = 200 + curiosity - 7 crash steps)
    entrance = next(r for r in rows if (r["floorplan"], r["start"]) == ("maze", "entrance"))
    assert 0.5 * 64.9 < float(entrance["reward_curiosity"]) < 2 * 64.9, entrance
    assert {(r["floorplan"], r["start"]) for r in rows} == {
        (p, s)
        for p, names in [
            ("maze", ["entrance", "north", "centre", "east"]),
            ("apartment", ["hallway", "bedroom1", "bedroom2", "living"]),
            ("apartment2", ["entry", "bedroom", "kitchen", "bathroom"]),
        ]
        for s in names
    }
    with open(tmp_path / "eval_summary.csv") as f:
        table = list(csv.DictReader(f))
    assert len(table) == 12 and all(float(t["success_rate"]) == 1.0 for t in table)
    with open(tmp_path / "eval_trajectories.csv") as f:
        header = f.readline().strip()
    assert header == "floorplan,start,episode,t,x,y,yaw,map_completeness"
    assert (tmp_path / "best_eval_map_apartment.pgm").is_file()


def test_frontier_maps_imported_ros_and_houseexpo_plans(tmp_path):
    img = np.zeros((70, 110), dtype=np.uint8)
    img[3:-3, 3:-3] = 254
    img[3:45, 55:58] = 0  # an inner wall with a gap at the bottom
    write_pgm(tmp_path / "lab.pgm", img)
    (tmp_path / "lab.yaml").write_text(
        yaml.safe_dump(
            {
                "image": "lab.pgm",
                "resolution": 0.05,
                "origin": [0.0, 0.0, 0.0],
                "negate": 0,
                "occupied_thresh": 0.65,
                "free_thresh": 0.196,
            }
        )
    )
    house = {
        "id": "house7",
        "bbox": {"min": [0, 0], "max": [6, 5]},
        "verts": [[0, 0], [6, 0], [6, 3], [3, 3], [3, 5], [0, 5]],
    }
    (tmp_path / "house7.json").write_text(json.dumps(house))
    for name in ("lab.yaml", "house7.json"):
        out = tmp_path / name.split(".")[0]
        summary, rows = _evaluate(
            out, f"env.floorplan={tmp_path / name}", "eval.starts=all", "eval.repeats=1"
        )
        assert len(rows) == 4  # auto-placed starts
        assert all(float(r["map_completeness"]) >= 0.93 for r in rows), rows
        assert summary["eval_success_rate"] == 1.0


def test_no_reachable_frontier_is_a_result_not_a_crash(tmp_path):
    # frontier regions must be 2 m long: the start room's doorway never is, so the explorer
    # finds nothing to go to and the episode ends with that reason, below C
    summary, rows = _evaluate(tmp_path, "algo.min_frontier_size=2.0", "eval.repeats=1")
    assert len(rows) == 1
    assert rows[0]["end_reason"] == "no_frontier" and rows[0]["success"] == "0"
    assert float(rows[0]["map_completeness"]) < 0.93 and int(rows[0]["actions"]) < 50
    assert summary["end_reasons"]["no_frontier"] == 1


def test_bad_eval_start_is_a_config_error(tmp_path):
    from mapexplore.envs.factory import ConfigError

    with pytest.raises(ConfigError, match=r"eval\.starts: 'kitchen' is not a start of maze"):
        _evaluate(tmp_path, "eval.starts=kitchen")
