"""The tour explorer (``algo=completion_tour``, ``mapexplore/agents/tour.py``): a benchmark
entrant that tours viewpoints over a learned map completion."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import ROOT, run_app
from hydra import compose, initialize_config_dir

from mapexplore.__main__ import CONFIG_PATH
from mapexplore.errors import CheckpointError, ConfigError

#: The committed completion the entrant's config names.
COMPLETION = "analysis/weights/completion_range2_s0.pt"


def cfg(*overrides):
    with initialize_config_dir(config_dir=CONFIG_PATH, version_base="1.3"):
        return compose("config", overrides=["+experiment=unseen_plans", "eval.generated_count=1",
                                            *overrides])  # fmt: skip


def _episode(c):
    from mapexplore.evaluation import evaluate_on
    from mapexplore.policies import SCRIPTED

    (ep,) = evaluate_on(c, SCRIPTED[c.algo.name](), plan="gen:rooms/test/0",
                        eval_set="final").episodes  # fmt: skip
    return ep


def test_a_tour_of_no_reach_is_nearest_frontier_and_one_over_the_completion_is_not():
    """With ``horizon=0`` nothing is predicted: the tour explorer takes the nearest frontier
    at each decision, and drives the nearest-frontier entrant's episode pose for pose. Over
    the committed completion it plans its own route, to C."""
    ref = _episode(cfg("algo=nearest_frontier"))
    none = _episode(cfg("algo=completion_tour", "algo.horizon=0", "algo.planner_every=5"))
    assert ref.poses.shape == none.poses.shape and np.array_equal(ref.poses, none.poses)
    tour = _episode(cfg("algo=completion_tour", f"algo.completion={ROOT / COMPLETION}"))
    assert tour.score[0] >= 0.93 and tour.poses.shape != ref.poses.shape  # at C, its own way


def test_a_held_stop_stays_first_while_it_lengthens_the_tour_by_at_most_hold():
    """Stops on a line at 1, 3 and 6 m from the robot, the last decision's at 3 m: the
    shortest tour takes them in line (6 m); with the held one first (3, 1, 6) it is 10 m."""
    from mapexplore.agents.tour import TourChoice

    x = np.array([0.0, 1.0, 3.0, 6.0])
    pair = np.abs(x[:, None] - x[None])
    choice = TourChoice()
    choice.exact = 9
    for hold, first in ((0.5, 1), (0.6, 1), (0.7, 2), (1.0, 2)):  # 10 / 6 = 1.67
        choice.hold = hold
        order = choice._hold(pair, [1, 2, 3], 2)
        assert order == ([1, 2, 3] if first == 1 else [2, 1, 3]), (hold, order)
    assert choice._hold(pair, [2, 1, 3], 2) == [2, 1, 3]  # first already


def test_pruning_drops_the_stop_the_drive_past_it_makes_redundant():
    """The robot at (0, 0), stops at (1, 1) and (2, 0): the drive straight to (2, 0) passes
    the viewpoint (1, 0), which sees what the stop at (1, 1) would, so that stop goes and
    the route is 2 m, not 2.83. The last stop alone sees its cell: it stays, and so does
    the first with ``keep_first``, or when nothing on the straight drive sees its cell. A
    route that needs nothing keeps one stop."""
    from scipy import sparse

    from mapexplore.agents.tour import Coverage, prune

    xy = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 0.0]])
    pair = np.linalg.norm(xy[:, None] - xy[None], axis=-1)
    # viewpoints: 0 the stop at (1, 1), 1 the stop at (2, 0), 2 the lattice cell (1, 0)
    legs = {(0, 1): [0], (1, 2): [1], (0, 2): [2, 1]}

    def sees(a, b):
        return legs[a, b]

    for sees_a, route in (([0], [0, 2]), ([], [0, 1, 2])):  # (1, 0) sees cell a, or nothing
        vis = sparse.csr_matrix(([1.0] * (2 + len(sees_a)), [0, 1, *sees_a],
                                 [0, 1, 2, 2 + len(sees_a)]), shape=(3, 2))  # fmt: skip
        covered = Coverage(vis, np.ones(2, dtype=bool))
        assert prune([0, 1, 2], pair, sees, covered, need=2) == route
        assert covered.count == 2 and covered.without([0, 1], []) == 0
        assert covered.count == 2  # without() leaves the counts as they were
    vis = sparse.csr_matrix(([1.0] * 3, [0, 1, 0], [0, 1, 2, 3]), shape=(3, 2))
    covered = Coverage(vis, np.ones(2, dtype=bool))
    assert prune([0, 1, 2], pair, sees, covered, need=2, keep_first=True) == [0, 1, 2]
    # with nothing needed, the stop whose leaving saves most goes, and one stays
    assert prune([0, 1, 2], pair, sees, Coverage(vis, np.ones(2, dtype=bool)), need=0) == [0, 1]


def test_a_pruned_kept_tour_keeps_its_goal_first_until_it_is_reached():
    """Kept stops at viewpoints 3, 7 and 9, the last decision's goal at 7 (cell (5, 5)) 2 m
    off: pruned, the kept tour takes it first and holds it there; once reached, or
    unpruned, the tour's own order stands."""
    from types import SimpleNamespace

    from mapexplore.agents.tour import TourChoice

    choice = TourChoice()
    choice.params = SimpleNamespace(goal_tolerance=0.3)
    choice.prune, choice.goal_view, choice.goal_cell = True, 0, (5, 5)
    where, index, d = {(5, 5): 7}, [3, 7, 9], np.zeros(10)
    d[7] = 2.0
    assert choice._goal_first([1, 2, 3], index, where, d) == ([2, 1, 3], True)
    assert choice._goal_first([3, 1, 2], index, where, d) == ([2, 3, 1], True)
    d[7] = 0.1  # reached
    assert choice._goal_first([1, 2, 3], index, where, d) == ([1, 2, 3], False)
    choice.prune, d[7] = False, 2.0
    assert choice._goal_first([1, 2, 3], index, where, d) == ([1, 2, 3], False)


def test_a_tour_with_a_cost_of_going_on_ends_where_going_on_is_cheap():
    """Stops at -1 and 2 m on a line from the robot: the shortest open tour takes -1 first
    (4 m); with going on from 2 m costing 10 and from -1 m nothing it ends at -1 m (5 m),
    exactly (Held-Karp) and by 2-opt."""
    from mapexplore.agents.tour import open_tour

    x = np.array([0.0, -1.0, 2.0])
    pair = np.abs(x[:, None] - x[None])
    end = np.array([10.0, 0.0, 10.0])
    for exact in (9, 1):
        assert open_tour(pair, exact) == [1, 2]
        assert open_tour(pair, exact, end=end) == [2, 1]
        assert open_tour(pair, exact, end=np.zeros(3)) == [1, 2]
    assert open_tour(pair[:1, :1], end=end[:1]) == []


def test_bad_tour_configs_and_completion_files_are_refused_with_a_message(tmp_path):
    from mapexplore.policies import TourSource

    with pytest.raises(ConfigError, match="cover in"):
        TourSource().make(cfg("algo=completion_tour", "algo.cover=1.5"), 0)
    with pytest.raises(ConfigError, match="hold and onward must be"):
        TourSource().make(cfg("algo=completion_tour", "algo.hold=-0.1"), 0)
    with pytest.raises(ConfigError, match="onward must be"):
        TourSource().make(cfg("algo=completion_tour", "algo.onward=-1"), 0)
    with pytest.raises(ConfigError, match="wall_weight > 0"):
        TourSource().make(cfg("algo=completion_tour", "algo.wall_weight=0"), 0)
    with pytest.raises(CheckpointError, match="no such file"):
        TourSource().make(cfg("algo=completion_tour", f"algo.completion={tmp_path}/no.pt"), 0)
    torch.save({"agent": {}}, tmp_path / "agent.pt")
    with pytest.raises(CheckpointError, match=r"not a map completion.*state_dict"):
        TourSource().make(cfg("algo=completion_tour", f"algo.completion={tmp_path}/agent.pt"), 0)
    (tmp_path / "junk.pt").write_text("not torch")
    proc = run_app("+experiment=unseen_plans", "algo=completion_tour", "eval.generated_count=1",
                   f"algo.completion={tmp_path}/junk.pt", f"hydra.run.dir={tmp_path}/run",
                   "logger=none", timeout=300)  # fmt: skip
    text = proc.stdout + proc.stderr
    assert proc.returncode != 0 and "Traceback" not in text, text[-2000:]
    assert "is not a readable torch file" in text


def test_the_board_names_a_tour_by_its_completion():
    from mapexplore.analysis.leaderboard import _entrant

    hydra = {"runtime": {"choices": {"algo": "completion_tour"}}}
    config = {"algo": {"completion": COMPLETION}, "eval": {"generated_family": "rooms"}}
    assert _entrant(hydra, config) == ("completion_tour:completion_range2_s0", "rooms")
    config["algo"]["completion"] = ""  # unknown cells taken as free
    assert _entrant(hydra, config) == ("completion_tour", "rooms")
