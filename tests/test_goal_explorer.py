"""The goal-choosing explorer: its decision env, masked choices, training, resume and tests."""

from __future__ import annotations

import csv
import json
import os

import numpy as np
import pandas as pd
import pytest
import torch
from conftest import run_app
from hydra import compose, initialize_config_dir
from torchrl.envs.utils import check_env_specs

from mapexplore.agents.goal_dqn import GoalDQNAgent, GoalDQNParams
from mapexplore.envs.decision import CANDIDATE_FEATURES, DecisionEnv
from mapexplore.envs.episode import episode_field, episode_values
from mapexplore.run.training import mean_path_at_c, score_test

from conftest import ROOT  # isort: skip

SMALL = ("env.floorplan=gen:rooms/train", "budget=smoke", "budget.max_steps=300",
         "algo=goal_dqn", "env.lidar.max_range=3.5")  # fmt: skip
EXPLORER = ("+experiment=explorer", "budget=explorer_smoke", "threads=1")


def cfg(*overrides):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose("config", overrides=[*SMALL, *overrides])


def _env(n, params: GoalDQNParams | None = None) -> DecisionEnv:
    return GoalDQNAgent.build_env(cfg(), params or GoalDQNParams(), 0, n, False)


def _script(name: str):
    """``analysis/NAME.py`` as a module."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, ROOT / "analysis" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _rows(path) -> list[dict]:
    with open(path / "episodes.csv") as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize("n", [None, 2])
def test_the_decision_env_meets_torchrl_specs(n):
    env = _env(n)
    check_env_specs(env)
    td = env.reset()
    k = GoalDQNParams().max_candidates
    assert td["observation"].shape[-1] == k * len(CANDIDATE_FEATURES)
    assert td["action_mask"].shape[-1] == k and td["action_mask"].any(-1).all()


def test_a_decision_drives_to_its_goal_and_pays_minus_the_path():
    """Each decision takes 1 .. decide_every control steps; the path terms sum to minus the
    distance driven; the first slot is the nearest goal."""
    params = GoalDQNParams(decide_every=10)
    env = _env(None, params)
    td = env.reset()
    lengths = env.robots[0].cands.lengths
    assert np.all(np.diff(lengths) >= 0)
    steps, paid = [], 0.0
    for _ in range(400):
        before = int(episode_field(td["episode"], "actions"))
        td["action"] = torch.tensor(0)
        td = env.step(td)
        nxt = td["next"]
        steps.append(int(episode_field(nxt["episode"], "actions")) - before)
        paid += float(nxt["reward"])
        if nxt["done"].item():
            break
        td = env.step_mdp(td)
    assert nxt["done"].item()
    assert 1 <= min(steps) and max(steps) <= params.decide_every
    ep = episode_values(nxt["episode"], env.reward_terms)
    assert float(ep["reward_path"]) == pytest.approx(-float(ep["trajectory_length_m"]), abs=1e-3)
    assert float(ep["reward"]) == pytest.approx(paid, abs=1e-3)
    bonus = params.reward_success * float(nxt["success"].item())
    assert float(ep["reward_success"]) == pytest.approx(bonus)


def test_an_empty_slot_wraps_round_to_a_goal_and_is_recorded_as_driven():
    env = _env(None)
    td = env.reset()
    goals = len(env.robots[0].cands.goals)
    td["action"] = torch.tensor(GoalDQNParams().max_candidates - 1)
    out = env.step(td)
    assert int(out["action"]) == (GoalDQNParams().max_candidates - 1) % min(goals, 16)
    assert bool(td["action_mask"][int(out["action"])])


def test_exploration_never_chooses_an_empty_slot():
    params = GoalDQNParams(eps_init=1.0, eps_end=1.0)
    env = _env(3, params)
    agent = GoalDQNAgent(env.observation_spec["observation"].shape[-1], env.action_spec,
                         params, torch.device("cpu"))  # fmt: skip
    td = env.reset()
    assert (~td["action_mask"]).any()
    for _ in range(20):
        agent.explore(td)
        assert td["action_mask"].gather(-1, td["action"].unsqueeze(-1)).all()


def test_the_learned_choice_runs_at_the_control_level_like_the_frontier(tmp_path):
    """Tested in the control env (each step 0.2 s), so its rows are those of the frontier
    entrants; a scorer that prefers the nearest goal maps a generated plan to C."""
    params = GoalDQNParams()
    env = _env(None, params)
    agent = GoalDQNAgent(env.observation_spec["observation"].shape[-1], env.action_spec,
                         params, torch.device("cpu"))  # fmt: skip

    class Nearest(torch.nn.Module):
        def forward(self, obs):
            x = obs.unflatten(-1, (params.max_candidates, len(CANDIDATE_FEATURES)))
            return -x[..., CANDIDATE_FEATURES.index("path_m")]

    agent.scorer = Nearest()
    from mapexplore.evaluation import evaluate

    c = cfg("env.floorplan=gen:rooms/test/0", "budget.max_steps=2000")
    test_env, policy = GoalDQNAgent.test_env(c, params, agent, 5)
    result = evaluate(policy, test_env, 1, keep="best")
    ep = result.episodes[0]
    totals = episode_values(ep.last["next", "episode"])
    assert len(ep.poses) == int(totals["actions"]) + 1
    assert bool(totals["success"])


def test_training_on_generated_plans_tests_on_the_val_split_and_resumes(tmp_path):
    """A smoke run of ``+experiment=explorer`` (two robots, T = 60 steps, so that each ends
    episodes): train rows name train-split plans, test rows val-split plans; killed after
    its first checkpoint it resumes to the end. Its page names the test kept as best.pt."""
    out = tmp_path / "sweep" / "seed=0"
    env = {**os.environ, "MAPEXPLORE_KILL_AFTER_CHECKPOINT": "80"}
    args = (*EXPLORER, "seed=0", "train.num_envs=2", "budget.max_steps=60", "train.best_by=path",
            f"hydra.run.dir={out}")  # fmt: skip
    killed = run_app(*args, env=env)
    assert killed.returncode == -9, killed.stderr[-3000:]
    done = run_app(*args)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "at frame 80" in done.stderr + done.stdout
    rows = _rows(out)
    train = [r for r in rows if r["phase"] == "train"]
    tests = [r for r in rows if r["phase"] == "eval"]
    assert train and all(r["floorplan"].startswith("rooms-train-") for r in train)
    assert tests and all(r["floorplan"].startswith("rooms-val-") for r in tests)
    assert [int(r["episode"]) for r in train] == list(range(len(train)))
    assert all(r["reward_path"] != "" for r in train)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["algo"] == "goal_dqn" and summary["frames"] == 160
    # best.pt is the periodic test of the best score by path, over the kill and the resume
    periodic = [r for r in tests if r["eval_set"] == "periodic"]
    scores = {}
    for r in periodic:
        row = {k: float(r[k]) for k in ("trajectory_length_m", "map_completeness")}
        scores.setdefault(int(r["env_steps"]), []).append({**row, "success": r["success"] == "1"})
    assert len(scores) == 2
    best = max(scores, key=lambda f: (score_test(scores[f], "path"), -f))
    assert torch.load(out / "best.pt", weights_only=False)["frames"] == best
    page = _script("build_explorer")
    page.main([str(out.parent), "--out", str(tmp_path / "page")])
    run = pd.read_csv(tmp_path / "page" / "runs.csv").iloc[0]
    assert run.best_by == "path" and run.best_frames == best
    assert (tmp_path / "page" / "curves.png").is_file()
    text = (tmp_path / "page" / "README.md").read_text()
    assert "with a 3.5 m lidar (range noise σ = 0.015 m)" in text
    # the page's command names the run's changes to the experiment, not its seed
    assert "budget=explorer_smoke train.num_envs=2 budget.max_steps=60 train.best_by=path`" in text
    ev = run_app("mode=eval", f"checkpoint={out / 'latest.pt'}", "env.floorplan=maze",
                 "budget=smoke", "budget.max_steps=200",
                 f"hydra.run.dir={tmp_path / 'ev'}")  # fmt: skip
    assert ev.returncode == 0, ev.stderr[-3000:]
    assert _rows(tmp_path / "ev")[0]["floorplan"] == "maze"


def test_a_test_scores_by_completeness_or_by_episodes_at_c_then_the_shorter_path():
    def row(success, path, completeness):
        return {"success": success, "trajectory_length_m": path, "map_completeness": completeness}

    two_long = [row(True, 30.0, 0.93), row(True, 10.0, 0.93)]
    two_short = [row(True, 12.0, 0.93), row(True, 8.0, 0.94)]
    one_short = [row(True, 5.0, 0.95), row(False, 90.0, 0.97)]
    assert mean_path_at_c(two_long) == 20.0 and mean_path_at_c([row(False, 9.0, 0.5)]) is None
    by_path = [score_test(rows, "path") for rows in (two_short, two_long, one_short)]
    assert by_path[0] > by_path[1] > by_path[2]  # the most episodes at C, then the shorter path
    assert score_test(two_short, "path") == pytest.approx(2 + 1 / 11)
    assert score_test(one_short, "completeness") == pytest.approx(0.96)
    assert score_test([], "path") == score_test([], "completeness") == -1.0


def test_the_committed_explorer_maps_a_built_in_plan_without_training(tmp_path):
    """The default explorer's weights are in the repository (analysis/weights): ``mode=eval``
    runs them on a plan they never saw, as on a fresh clone."""
    weights = ROOT / "analysis" / "weights" / "goal_dqn_rooms.pt"
    assert weights.is_file() and weights.stat().st_size < 5_000_000
    out = tmp_path / "ev"
    proc = run_app("mode=eval", f"checkpoint={weights}", "env.floorplan=apartment",
                   "eval.starts=first", "eval.repeats=1", "eval.steps_per_m2=25",
                   "env.lidar.max_range=3.5", "budget=smoke", f"hydra.run.dir={out}")  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    row = _rows(out)[0]
    assert row["floorplan"] == "apartment" and row["success"] == "1", row
    # its route, drawn on its final map: at least 600 px a side, the route's green plenty
    from PIL import Image

    route = np.asarray(Image.open(out / "best_eval_route.png").convert("RGB"))
    assert min(route.shape[:2]) >= 600
    metres = float(row["trajectory_length_m"])
    assert metres > 3 and (route == (30, 150, 60)).all(-1).sum() > 10 * metres
    assert "best_eval_route.png" in proc.stderr + proc.stdout  # named at the end


def test_the_rescuer_takes_the_nearest_goal_while_the_map_does_not_grow():
    from mapexplore.agents.frontier import Candidates
    from mapexplore.envs.decision import GoalExplorer
    from mapexplore.floorplan.model import GridSpec

    class Farthest(torch.nn.Module):
        def forward(self, obs):
            return torch.arange(16, dtype=torch.float32).expand(obs.shape[0], 16)

    grid = GridSpec(origin_x=0.0, origin_y=0.0, width=40, height=40, resolution=0.05)
    x = GoalExplorer(grid, 0.1, 0.2, 1.0, qnet=Farthest(), max_candidates=16,
                     sensor_range=3.5, rescue_steps=10, rescue_area_m2=1.0)  # fmt: skip
    cands = Candidates([(5, 5), (10, 10), (20, 20)], np.array([0.3, 0.6, 1.2]),
                       np.array([6, 12, 24]), np.ones(3), None)  # fmt: skip
    ternary = np.zeros((40, 40), dtype=np.int8)
    x._seen = (ternary, np.zeros(3))
    x.known = list(range(0, 11 * 1000, 1000))  # 1000 cells (2.5 m²) a step: growing
    assert x.choose(cands) == 2 and x.rescues == 0
    x.known = [500] * 11  # no growth over the window
    assert x.choose(cands) == 0 and x.rescues == 1 and x.decisions == 2
    x.rescue_steps = 0
    assert x.choose(cands) == 2


@pytest.mark.parametrize(
    "override, says",
    [
        ("algo.max_candidates=0", "max_candidates and decide_every must be at least 1"),
        ("algo.scorer=transformer", "scorer must be one of deepsets, attention, not 'transformer'"),
        ("algo.attention_heads=3", "hidden (128) must be a multiple of attention_heads (3)"),
    ],
)
def test_a_bad_goal_explorer_is_one_line(tmp_path, override, says):
    scorer = () if "scorer" in override else ("algo.scorer=attention",)
    proc = run_app("algo=goal_dqn", override, *scorer, "budget=explorer_smoke",
                   f"hydra.run.dir={tmp_path / 'run'}")  # fmt: skip
    text = proc.stderr + proc.stdout
    assert proc.returncode == 2 and "Traceback" not in text, text[-2000:]
    assert f"bad value in algo: {says}" in text


def test_the_attention_scorer_sees_every_goal_and_none_of_the_empty_slots():
    """``algo.scorer=attention``: the slots' order does not matter (their values move with
    them), empty slots change no goal's value, a row without goals stays finite, and a goal's
    value depends on where the other goals lie."""
    from mapexplore.agents.goal_dqn import AttentionScorer, make_scorer

    torch.manual_seed(0)
    k, f = 6, len(CANDIDATE_FEATURES)
    net = make_scorer(GoalDQNParams(scorer="attention", hidden=32, max_candidates=k), f)
    assert isinstance(net, AttentionScorer)
    x = torch.rand(2, 3, k, f)
    x[..., 0] = torch.tensor([1.0, 1, 1, 1, 0, 0])
    q = net(x.flatten(-2))
    assert q.shape == (2, 3, k) and torch.isfinite(q).all()
    perm = torch.tensor([3, 0, 5, 1, 4, 2])
    assert torch.allclose(net(x[..., perm, :].flatten(-2)), q[..., perm], atol=1e-5)
    y = x.clone()
    y[..., 4:, 1:] = torch.rand(2, 3, 2, f - 1)  # other features in the empty slots
    assert torch.allclose(net(y.flatten(-2))[..., :4], q[..., :4], atol=1e-5)
    moved = x.clone()
    moved[..., 3, CANDIDATE_FEATURES.index("turn")] += 0.5  # goal 3 elsewhere
    assert not torch.allclose(net(moved.flatten(-2))[..., 0], q[..., 0], atol=1e-4)
    empty = torch.zeros(1, k * f)
    assert torch.isfinite(net(empty)).all()


def test_an_attention_explorer_trains_and_its_checkpoint_tests_a_built_in_plan(tmp_path):
    out = tmp_path / "run"
    proc = run_app(*EXPLORER, "algo.scorer=attention", "train.num_envs=2", "budget.max_steps=60",
                   f"hydra.run.dir={out}")  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    saved = torch.load(out / "latest.pt", weights_only=False)
    assert saved["config"]["algo"]["scorer"] == "attention"
    assert any(".encoder.layers.1.self_attn." in name for name in saved["agent"]["loss"])
    ev = run_app("mode=eval", f"checkpoint={out / 'latest.pt'}", "env.floorplan=maze",
                 "budget=smoke", "budget.max_steps=200",
                 f"hydra.run.dir={tmp_path / 'ev'}")  # fmt: skip
    assert ev.returncode == 0, ev.stderr[-3000:]
    assert _rows(tmp_path / "ev")[0]["floorplan"] == "maze"


def test_hand_scores_rank_by_path_and_their_page_reads_the_episodes():
    """``analysis/hand_scores.py``: weight 0 is the nearest goal; the page's ratios are those
    of the episodes file (on the plans both mapped)."""

    hs = _script("hand_scores")
    slots, width = 4, len(CANDIDATE_FEATURES)
    obs = torch.rand(slots, width)
    score = hs.HandScore("gain", 0.0, slots)(obs.reshape(1, -1))
    assert torch.equal(score[0], -obs[:, CANDIDATE_FEATURES.index("path_m")])
    rows = [("nearest", 0.0, "a", 1, 10.0), ("nearest", 0.0, "b", 1, 20.0),
            ("gain", 1.0, "a", 1, 8.0), ("gain", 1.0, "b", 0, 99.0)]  # fmt: skip
    episodes = pd.DataFrame(rows, columns=["score", "weight", "floorplan", "success", "path_m"])
    page = hs.page(episodes, "rooms")
    assert "| gain | 1 | 1/2 | 0.800 (0.800–0.800) |" in page  # plan b: gain did not map it
    # the tour score's lookahead: greedy nearest-neighbour tours over 0, 1 and 3 on a line
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]])
    assert np.allclose(hs.tour_lengths(xy), [3.0, 4.0, 3.0])


def test_hand_scores_only_refuses_unknown_scores_and_a_missing_episodes_file(tmp_path, capsys):
    """``--only`` names scores that exist, and replaces rows of an episodes file that does."""

    hs = _script("hand_scores")
    with pytest.raises(SystemExit):
        hs.main(["--only", "tuor", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert "--only: unknown scores ['tuor']; the scores are nearest, gain" in err
    with pytest.raises(SystemExit):
        hs.main(["--only", "tour", "--out", str(tmp_path)])
    assert "which does not exist" in capsys.readouterr().err


def test_hand_scores_take_their_scores_and_keep_their_config_changes(tmp_path, capsys):
    """``--scores`` reads ``NAME:WEIGHT`` (negative weights too), the nearest goal first;
    rows made with ``--set`` are not rebuilt or replaced without the same changes."""

    hs = _script("hand_scores")
    assert hs.parse_scores("tour:0.5,size:-0.5") == [
        ("nearest", 0.0), ("tour", 0.5), ("size", -0.5)]  # fmt: skip
    assert hs.parse_scores("size:1,nearest:0") == [("nearest", 0.0), ("size", 1.0)]
    for bad, says in [("walk:1", "unknown score 'walk'"), ("tour:x", "is not a number")]:
        with pytest.raises(SystemExit):
            hs.main(["--scores", bad, "--out", str(tmp_path)])
        assert says in capsys.readouterr().err
    rows = [("nearest", 0.0, "a", 1, 10.0), ("size", -0.5, "a", 1, 9.0)]
    (tmp_path / "rooms").mkdir()
    pd.DataFrame(rows, columns=["score", "weight", "floorplan", "success", "path_m"]).to_csv(
        tmp_path / "rooms" / "episodes.csv", index=False
    )
    (tmp_path / "rooms" / "protocol.json").write_text('{"set": ["env.lidar.max_range=2"]}')
    with pytest.raises(SystemExit):
        hs.main(["--page-only", "--out", str(tmp_path)])
    assert "made with --set env.lidar.max_range=2, not (none)" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        hs.main(["--only", "size", "--scores", "size:-0.5", "--out", str(tmp_path)])
    assert "not (none)" in capsys.readouterr().err
    hs.main(["--page-only", "--set", "env.lidar.max_range=2", "--out", str(tmp_path)])
    page = (tmp_path / "rooms" / "README.md").read_text()
    assert "changed by `env.lidar.max_range=2`" in page
    assert "| size | -0.5 | 1/1 | 0.900 (0.900–0.900) |" in page


def test_rollout_bound_at_one_goal_is_nearest_frontier_and_its_copies_repeat_the_run(
    monkeypatch,
):
    """``analysis/rollout_bound.py``: with one goal tried it drives nearest frontier's route
    (the hand scores' committed ``nearest`` row); a pickled copy of env and explorer taken at
    the start drives the same route again; the page reads the episodes."""
    import importlib.util
    import sys

    from mapexplore.run.training import dump_snapshot, load_snapshot

    spec = importlib.util.spec_from_file_location(
        "rollout_bound", ROOT / "analysis" / "rollout_bound.py"
    )
    rb = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "rollout_bound", rb)  # its explorer class pickles by name
    spec.loader.exec_module(rb)
    cfg, params = rb.config()
    env, explorer, steps = rb.make(cfg, params, "gen:rooms/val/0")
    chooser = rb.Rollout(explorer, 1, steps)
    with torch.no_grad():
        explorer.reset()
        td = env.reset()
        snap, explorer_blob = dump_snapshot((env, td)), dump_snapshot(explorer)
        success, path = rb.drive(env, explorer, td, steps)
        env2, td2 = load_snapshot(snap)
        copy = load_snapshot(explorer_blob)
        assert copy.hook is None and copy.before is None
        again = rb.drive(env2, copy, td2, steps)
    nearest = pd.read_csv(ROOT / "analysis/results/explorer/hand_scores/rooms/episodes.csv")
    row = nearest[(nearest["score"] == "nearest") & (nearest["floorplan"] == "gen:rooms/val/0")]
    assert success and round(path, 4) == row["path_m"].item()
    assert chooser.rollouts == 0 and again == (success, path)
    rows = [(1, "a", 1, 10.0, 0), (1, "b", 1, 20.0, 0), (3, "a", 1, 9.0, 30), (3, "b", 0, 25.0, 50)]
    episodes = pd.DataFrame(rows, columns=["k", "floorplan", "success", "path_m", "rollouts"])
    assert "| 3 | shared | 2 | 1/2 | 0.900 (0.900–0.900) | 40 |" in rb.page(episodes, "rooms")
    fresh = pd.DataFrame([(3, "a", 1, 11.0, 30, "fresh")], columns=[*episodes.columns, "noise"])
    both = rb.page(pd.concat([episodes, fresh]), "rooms")  # rows without noise: shared
    assert "| 3 | shared | 2 |" in both
    assert "| 3 | fresh | 1 | 1/1 | 1.100 (1.100–1.100) | 30 |" in both
    assert "| a | 0.900 | 1.100 |" in both and "| b |" not in both  # b ran with shared only
    assert "| all (1) | 0.900 | 1.100 |" in both


def test_the_scripts_config_changes_reach_the_explorers_params():
    """``--set algo.KEY=VALUE`` of the analysis scripts changes the goal explorer's params,
    not only the config beside them."""
    import sys

    sys.path.insert(0, str(ROOT / "analysis"))
    from rollout_bound import config

    cfg, params = config(["algo.decide_when_seen=false", "env.lidar.max_range=2"])
    assert params.decide_when_seen is False and cfg.env.lidar.max_range == 2
    assert config([])[1].decide_when_seen is True


def _refuses_other_changes(main, out, rows: pd.DataFrame, capsys) -> None:
    """A script's ``main`` refuses ``--resume`` and ``--page-only`` without ``--set`` on a
    `rooms` folder of ``rows`` made with ``--set env.lidar.max_range=2``."""
    (out / "rooms").mkdir()
    rows.to_csv(out / "rooms" / "episodes.csv", index=False)
    (out / "rooms" / "protocol.json").write_text('{"set": ["env.lidar.max_range=2"]}')
    for flag in ("--resume", "--page-only"):
        with pytest.raises(SystemExit):
            main([flag, "--out", str(out)])
        err = capsys.readouterr().err
        assert "was made with --set env.lidar.max_range=2, not (none)" in err, err


def test_rollout_bound_resume_keeps_its_rows_and_needs_an_episodes_file(tmp_path, capsys):
    """``--resume`` runs only the ``(k, plan)`` rows an episodes file lacks; it and
    ``--page-only`` refuse a folder without one, or one made with other ``--set`` changes."""

    rb = _script("rollout_bound")
    for flag in ("--resume", "--page-only"):
        with pytest.raises(SystemExit):
            rb.main([flag, "--out", str(tmp_path)])
        assert f"{flag} reads {tmp_path / 'rooms' / 'episodes.csv'}, which does not exist" in (
            capsys.readouterr().err
        )
    done = pd.DataFrame([{"k": 1, "floorplan": "gen:rooms/val/0", "success": 1, "path_m": 1.5,
                          "decisions": 3, "rollouts": 0}])  # fmt: skip
    out = tmp_path / "episodes.csv"
    rows = rb.run("rooms", 1, [1], out, done)  # nothing left to run: no episode is driven
    assert rows.to_dict("records") == done.assign(noise="shared").to_dict("records")
    assert not out.exists()
    _refuses_other_changes(rb.main, tmp_path, done, capsys)
    rb.main(["--page-only", "--set", "env.lidar.max_range=2", "--out", str(tmp_path)])
    assert "changed by `env.lidar.max_range=2`" in (tmp_path / "rooms" / "README.md").read_text()


def test_known_plan_route_sees_up_to_walls_and_range_and_tours_shortest_first(
    monkeypatch, tmp_path
):
    """``analysis/known_plan_route.py``: a viewpoint sees free cells within range and not
    through a wall; the open tour is the shortest (brute force) on small sets and visits
    every point on large ones; the page's ratios read the episodes, the shortest route a
    plan included."""
    import itertools
    from types import SimpleNamespace

    monkeypatch.syspath_prepend(str(ROOT / "analysis"))
    kpr = _script("known_plan_route")
    free = np.zeros((40, 40), dtype=bool)
    free[1:-1, 1:-1] = True
    wall = ~free
    wall[:, 20] = True
    free[:, 20] = False
    plan = SimpleNamespace(grid=SimpleNamespace(resolution=0.05), free_mask=free,
                           wall_mask=wall, clearance=np.ones(free.shape))  # fmt: skip
    views, vis = kpr.visibility(plan, spacing=0.25, margin=0.0, sensor_range=0.5)
    i = int(np.flatnonzero((views[:, 0] == 10) & (views[:, 1] == 10))[0])
    seen = vis[i].toarray().reshape(40, 40) > 0
    assert seen[10, 15] and seen[10, 18] and seen[14, 14]
    assert not seen[10, 25] and not seen[25, 10] and not seen[0, 10]  # wall, range, border
    assert not (seen & ~free).any()
    rng = np.random.default_rng(0)
    for n in (2, 5, 7):
        xy = rng.random((n, 2))
        dist = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1))
        tour = kpr.open_tour(dist)

        def length(t, dist=dist):
            return sum(dist[a, b] for a, b in zip([0, *t[:-1]], t, strict=True))

        best = min(itertools.permutations(range(1, n)), key=length)
        assert sorted(tour) == list(range(1, n)) and np.isclose(length(tour), length(best))
    xy = rng.random((20, 2))
    dist = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1))
    assert sorted(kpr.open_tour(dist)) == list(range(1, 20))
    rows = [("nearest", "a", 1, 10.0), ("nearest", "b", 1, 20.0), ("lam=1", "a", 1, 9.0),
            ("lam=1", "b", 1, 20.0), ("tour=0.95", "a", 1, 11.0),
            ("tour=0.95", "b", 1, 16.0)]  # fmt: skip
    episodes = pd.DataFrame(rows, columns=["route", "floorplan", "success", "path_m"])
    text = kpr.page(episodes, "rooms", 0.25, 20)
    assert "| lam=1 | 2 | 2/2 | 0.967 (0.900–1.000) |" in text
    assert "| shortest of these a plan | 2 | 2/2 | 0.833 (0.800–0.900) |" in text
    kpr.figure(episodes, "rooms", tmp_path / "ratios.png")
    from PIL import Image

    assert Image.open(tmp_path / "ratios.png").size[0] > 400


def test_known_plan_route_set_changes_the_config_and_stays_with_its_rows(
    monkeypatch, tmp_path, capsys
):
    """``--set KEY=VALUE`` reaches the benchmark's config, and the routes drive the committed
    2 m lidar rows on the first `rooms` val plan; a folder made with one ``--set`` refuses
    ``--resume`` or ``--page-only`` with another."""
    monkeypatch.syspath_prepend(str(ROOT / "analysis"))
    kpr = _script("known_plan_route")
    cfg, _ = kpr.config(["env.lidar.max_range=2"])
    assert cfg.env.lidar.max_range == 2 and cfg.eval.steps_per_m2 == 25  # the rest as it was
    rows = kpr.run("rooms", 1, [], [0.9], 0.25, 20, overrides=["env.lidar.max_range=2"])
    results = ROOT / "analysis/results/explorer"
    done = pd.read_csv(results / "known_plan_route_range2/rooms/episodes.csv")
    done = done[done["floorplan"] == "gen:rooms/val/0"].set_index("route")
    wide = pd.read_csv(results / "known_plan_route/rooms/episodes.csv")
    wide = wide[wide["floorplan"] == "gen:rooms/val/0"].set_index("route")
    assert list(rows["route"]) == ["nearest", "tour=0.9"]
    for row in rows.to_dict("records"):
        assert row["path_m"] == done.loc[row["route"], "path_m"], row
    assert rows["path_m"].iloc[0] != wide.loc["nearest", "path_m"]  # not the 3.5 m route
    row = {"route": "nearest", "floorplan": "gen:rooms/val/0", "success": 1, "path_m": 1.5}
    _refuses_other_changes(kpr.main, tmp_path, pd.DataFrame([row]), capsys)


def test_known_plan_routes_repeat_their_committed_rows(monkeypatch):
    """``analysis/known_plan_route.py`` drives, on the first `rooms` val plan, the paths of
    its committed episodes: nearest frontier, a greedy route and a tour."""
    monkeypatch.syspath_prepend(str(ROOT / "analysis"))
    kpr = _script("known_plan_route")
    rows = kpr.run("rooms", 1, [1.0], [0.95], spacing=0.25, min_gain=20)
    done = pd.read_csv(ROOT / "analysis/results/explorer/known_plan_route/rooms/episodes.csv")
    done = done[done["floorplan"] == "gen:rooms/val/0"].set_index("route")
    assert list(rows["route"]) == ["nearest", "lam=1", "tour=0.95"]
    for row in rows.to_dict("records"):
        assert row["success"] == 1
        assert row["path_m"] == done.loc[row["route"], "path_m"], row


def _labels_script(monkeypatch):
    """``analysis/rollout_labels.py``, with ``rollout_bound`` importable by name (its explorer
    class pickles by name)."""
    import sys

    monkeypatch.syspath_prepend(str(ROOT / "analysis"))
    monkeypatch.setitem(sys.modules, "rollout_bound", _script("rollout_bound"))
    return _script("rollout_labels")


def test_rollout_labels_leave_the_nearest_route_as_it_is_and_price_the_second_goal(monkeypatch):
    """``analysis/rollout_labels.py``: labelling drives copies only, so the episode's route
    is nearest frontier's; each label prices goal 0 by that route and goal 1 by a copy that
    reached C, and holds an observation with both goals in it."""
    rl = _labels_script(monkeypatch)
    rb = __import__("rollout_bound")
    cfg, params = rb.config()
    labels = rl.label_plan(cfg, params, "gen:rooms/train/1", 2, 20, 0)
    env, explorer, steps = rb.make(cfg, params, "gen:rooms/train/1")
    with torch.no_grad():
        explorer.reset()
        success, path = rb.drive(env, explorer, env.reset(), steps)
    n = len(labels["obs"])
    assert success and labels["episode_success"] and labels["episode_path_m"] == path
    assert 10 < n <= 20 < labels["decisions"] and labels["path_m"].shape == (n, 2)
    assert (labels["path_m"][:, 0] == path).all() and labels["success"].all()
    assert labels["mask"][:, :2].all() and labels["obs"].shape == (n, 16 * len(CANDIDATE_FEATURES))
    assert (labels["path_m"][:, 1] != path).any()  # some second goal changes the route


def test_a_fit_to_rollout_labels_learns_which_goal_the_rollout_takes(monkeypatch):
    """``analysis/fit_rollout_labels.py`` fits the scorer to labels whose second goal is the
    shorter route when the first goal has little unknown near it: on held-out plans it
    picks the shorter goal and saves most of what the labels' best choice saves."""
    monkeypatch.syspath_prepend(str(ROOT / "analysis"))
    fr = _script("fit_rollout_labels")
    g = torch.Generator().manual_seed(0)
    n, k, f = 1000, 16, len(CANDIDATE_FEATURES)
    x = torch.zeros(n, k, f)
    x[:, :4, 0] = 1.0
    x[:, :4, 1:] = torch.rand(n, 4, f - 1, generator=g)
    x[:, :4, CANDIDATE_FEATURES.index("path_m")] = torch.sort(x[:, :4, 1], -1).values
    near = x[:, 0, CANDIDATE_FEATURES.index("unknown_near")]
    second = 20.0 + torch.where(near < 0.5, -1.0, 1.0)
    data = {"obs": x.flatten(1), "mask": x[..., 0] > 0,
            "path_m": torch.stack([torch.full((n,), 20.0), second], 1).double(),
            "success": torch.ones(n, 2, dtype=torch.bool), "plan": torch.arange(n) % 10,
            "plans": 10}  # fmt: skip
    scorer, m = fr.fit(data, GoalDQNParams(hidden=32), seed=0, epochs=300, lr=3e-3)
    assert m["labels"] == 200 and m["train_labels"] == 800
    assert m["agree"] > 0.9 and m["saved_m"] > 0.8 * m["best_m"] > 0
    q = fr.FirstSlots(scorer, 2)(data["obs"][:5])
    assert (q[:, 2:] == -1e9).all() and q.shape == (5, k)
    assert fr.noise(data) is None
    # a draw that repeats the labels' own noise picks as they do; one reversed, never
    drawn = data["path_m"][:, None].repeat(1, 2, 1)
    same = fr.noise({**data, "draw_path_m": drawn, "draw_success": torch.ones(n, 2, 2) > 0})
    assert same["fair_m"] == same["best_m"] > 0 and same["agree"] == 1 and same["spread_m"] == 0
    flipped = fr.noise({**data, "draw_path_m": drawn.flip(-1),
                        "draw_success": torch.ones(n, 2, 2) > 0})  # fmt: skip
    assert flipped["agree"] == 0 and flipped["fair_m"] < 0
    assert 0 < same["nearest_agrees"] < 1


def test_rollout_labels_draw_the_noise_anew_and_repeat_a_draw(monkeypatch):
    """``rollout_bound.reseed`` gives a copy's noise generators (sensor and SLAM) a new
    stream: two copies with one entropy drive one route, another entropy another; labels
    made with ``draws`` price both goals in each draw."""
    from mapexplore.run.training import dump_snapshot, load_snapshot

    rl = _labels_script(monkeypatch)
    rb = __import__("rollout_bound")
    cfg, params = rb.config()
    env, explorer, steps = rb.make(cfg, params, "gen:rooms/train/1")
    with torch.no_grad():
        explorer.reset()
        snap, blob = dump_snapshot((env, env.reset())), dump_snapshot(explorer)
        routes = []
        for entropy in ([1], [1], [2]):
            copy_env, td = load_snapshot(snap)
            assert rb.reseed(copy_env, entropy) == 2
            routes.append(rb.drive(copy_env, load_snapshot(blob), td, steps))
    assert routes[0] == routes[1] != routes[2] and all(ok for ok, _ in routes)
    labels = rl.label_plan(cfg, params, "gen:rooms/train/1", 2, 3, 0, draws=2)
    n = len(labels["obs"])
    assert n > 0 and labels["draw_path_m"].shape == (n, 2, 2) and labels["draw_success"].all()
