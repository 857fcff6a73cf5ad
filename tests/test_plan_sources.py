"""Plan sources and a floor plan per robot: lists, directories, globs and the generator."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import torch
import yaml

from mapexplore.envs.factory import make_base_env
from mapexplore.errors import FloorPlanError
from mapexplore.floorplan import load_floorplan
from mapexplore.floorplan.generate import generate, to_yaml_dict
from mapexplore.floorplan.sources import GeneratedPlans, OnePlan, PlanList, open_source
from mapexplore.sensors.lidar import Lidar


def test_sources_by_spec(tmp_path):
    assert isinstance(open_source("maze"), OnePlan)
    assert isinstance(open_source("gen:rooms/test/3"), OnePlan)
    assert isinstance(open_source(["maze"]), OnePlan)
    both = open_source(["maze", "apartment"])
    assert isinstance(both, PlanList) and both.varies
    assert [p.name for p in both.plans] == ["maze", "apartment"]
    gen = open_source("gen:dungeon/train")
    assert isinstance(gen, GeneratedPlans) and gen.name == "gen:dungeon/train"
    for i in range(3):
        (tmp_path / f"p{i}.yaml").write_text(
            yaml.safe_dump(to_yaml_dict(generate("rooms", "val", i)))
        )
    (tmp_path / "p0.starts.yaml").write_text("starts: {a: [1, 1, 0]}\n")  # a sidecar, not a plan
    folder = open_source(str(tmp_path))
    assert [p.name for p in folder.plans] == ["rooms-val-0", "rooms-val-1", "rooms-val-2"]
    globbed = open_source(str(tmp_path / "p[12].yaml"))
    assert [p.name for p in globbed.plans] == ["rooms-val-1", "rooms-val-2"]


@pytest.mark.parametrize(
    "spec, message",
    [
        ("gen:castle/train", "unknown plan family"),
        ("gen:rooms/holdout", "unknown split"),
        ("/nonexistent/*.yaml", "no plan files"),
    ],
)
def test_bad_sources_name_the_problem(spec, message):
    with pytest.raises(FloorPlanError, match=message):
        open_source(spec)


def test_empty_directory_is_an_error(tmp_path):
    with pytest.raises(FloorPlanError, match="no plan files"):
        open_source(str(tmp_path))


def test_a_plan_in_a_larger_frame_keeps_its_geometry():
    source = open_source(["maze", "apartment"])
    frame = source.frame
    for plan in source.plans:
        own = load_floorplan(plan.name)
        assert plan.grid == frame and plan.free_mask.shape == frame.shape
        assert plan.free_area_m2 == pytest.approx(own.free_area_m2)
        np.testing.assert_array_equal(plan.walls, own.walls)
        # the same point falls on a free cell of both rasters
        s = own.starts[0]
        r, c = frame.world_to_cell(s.x, s.y)
        r0, c0 = own.grid.world_to_cell(s.x, s.y)
        assert plan.free_mask[r, c] and own.free_mask[r0, c0]
    for i in range(5):  # every generated plan fits its family's frame
        gen = open_source("gen:dungeon/test")
        _, plan = gen.draw(np.random.default_rng(i))
        assert plan.grid == gen.frame


def _rollout(env, steps: int, seed: int):
    env.set_seed(seed)
    td = env.reset()
    gen = torch.Generator().manual_seed(seed)
    out, actions = [td.clone()], []
    for _ in range(steps):
        low, high = env.action_spec.space.low, env.action_spec.space.high
        td["action"] = low + (high - low) * torch.rand(low.shape, generator=gen)
        actions.append(td["action"].clone())
        td = env.step(td)["next"]
        out.append(td.clone())
    return out, actions


def test_each_robot_senses_and_maps_its_own_plan():
    """A batch over two plans: every robot's scan is the lidar's on its own plan, and its
    pose, scan and map completeness match one robot alone in that plan, driven the same."""
    env = make_base_env(["maze", "apartment"], num_envs=4, seed=5)
    steps, actions = _rollout(env, 30, seed=5)
    base = env.base_env
    names = [p.name for p in base.plans]
    assert set(names) == {"maze", "apartment"}  # this seed draws both
    ids = steps[0]["plan_id"].reshape(-1).tolist()
    assert [base.source.describe(i)[0] for i in ids] == names
    for i, plan in enumerate(base.plans):
        lidar = Lidar(plan.wall_edges, base.sim.lidar)
        pose = steps[-1]["true_pose"][i].double().numpy()[None]
        np.testing.assert_allclose(lidar.exact(pose)[0], steps[-1]["scan"][i].numpy(), atol=1e-4)
        alone = make_base_env(plan.name, num_envs=None, seed=5, start=base.start_names[i])
        td = alone.reset()
        np.testing.assert_allclose(td["true_pose"].numpy(), steps[0]["true_pose"][i].numpy())
        for t in range(1, len(steps)):
            td["action"] = actions[t - 1][i]
            td = alone.step(td)["next"]
        np.testing.assert_allclose(
            td["true_pose"].numpy(), steps[-1]["true_pose"][i].numpy(), atol=1e-4
        )
        assert float(td["map_completeness"]) == pytest.approx(
            float(steps[-1]["map_completeness"][i]), abs=2e-3
        )


def test_robots_redraw_their_plan_at_their_own_reset():
    env = make_base_env("gen:rooms/train", num_envs=3, seed=2)
    env.set_seed(2)
    td = env.reset()
    before = [p.name for p in env.base_env.plans]
    assert len(set(before)) == 3
    mask = torch.tensor([[False], [True], [False]])
    td["_reset"] = mask
    td = env.reset(td)
    after = [p.name for p in env.base_env.plans]
    assert after[0] == before[0] and after[2] == before[2] and after[1] != before[1]
    assert float(td["map_completeness"][1]) > 0  # the new plan's first scan, counted on its mask
    c = float(td["map_completeness"][1])
    assert c < 1.0


def test_the_same_seed_draws_the_same_plans():
    def names(seed):
        env = make_base_env("gen:dungeon/train", num_envs=2, seed=seed)
        env.set_seed(seed)
        td = env.reset()
        seen = [p.name for p in env.base_env.plans]
        for _ in range(2):
            td["_reset"] = torch.ones(2, 1, dtype=torch.bool)
            td = env.reset(td)
            seen += [p.name for p in env.base_env.plans]
        return seen

    assert names(7) == names(7)
    assert names(7) != names(8)


def test_a_batch_with_its_own_plans_pickles_and_goes_on():
    env = make_base_env(["maze", "apartment", "apartment2"], num_envs=3, seed=1)
    steps, _ = _rollout(env, 10, seed=1)
    copy = pickle.loads(pickle.dumps(env))
    a, b = steps[-1].clone(), steps[-1].clone()
    a["_reset"] = b["_reset"] = torch.tensor([[True], [False], [True]])
    a, b = env.reset(a), copy.reset(b)
    assert [p.name for p in env.base_env.plans] == [p.name for p in copy.base_env.plans]
    for _ in range(5):
        a["action"] = b["action"] = torch.tensor([[0.2, 0.3]] * 3)
        a, b = env.step(a)["next"], copy.step(b)["next"]
    torch.testing.assert_close(a["true_pose"], b["true_pose"])
    torch.testing.assert_close(a["map_completeness"], b["map_completeness"])


def test_the_particle_filter_maps_each_robots_plan():
    from functools import partial

    from mapexplore.slam.rbpf import RBPFMapper

    env = make_base_env(
        "gen:dungeon/train", num_envs=2, seed=0, mapper=partial(RBPFMapper, particles=5)
    )
    env.set_seed(0)
    td = env.reset()
    for k in range(30):
        td["action"] = torch.tensor([[0.2, 0.4]] * 2)
        td = env.step(td)["next"]
        if k == 10:
            td["_reset"] = torch.tensor([[True], [False]])
            td = env.reset(td)
    grids = env.transform.mapper.grids
    for i, plan in enumerate(env.base_env.plans):  # each robot's particles count its own plan
        assert grids.free_totals[i] == plan.free_mask.sum()
    assert (grids.owner == np.repeat([0, 1], 5)).all()
    error = (td["slam_pose"][:, :2] - td["true_pose"][:, :2]).norm(dim=-1)
    assert (error < 0.2).all() and (td["map_completeness"] > 0.1).all()


def test_a_training_job_on_generated_plans_names_each_episodes_plan(tmp_path):
    import csv

    from conftest import run_app

    out = tmp_path / "run"
    proc = run_app("budget=smoke", "env.floorplan=gen:rooms/train", "logger=none",
                   "eval.gif=none", f"hydra.run.dir={out}")  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    with open(out / "episodes.csv") as f:
        rows = list(csv.DictReader(f))
    train = [r for r in rows if r["phase"] == "train"]
    assert train and all(r["floorplan"].startswith("rooms-train-") for r in rows)
    assert len({r["floorplan"] for r in train}) > 1  # robots and resets draw their own
    assert all(r["start"] == "start" for r in rows)
    summary = (out / "summary.json").read_text()
    assert '"floorplan": "gen:rooms/train"' in summary
    from mapexplore.analysis import figures, load_runs

    runs = load_runs(out)
    assert list(runs.runs["trained_on"]) == ["gen:rooms/train"]
    fig = figures.learning_curves(runs, 2, trained_on="gen:rooms/train")
    assert fig is not None


@pytest.mark.slow  # CI runs it with the slow tests
def test_a_run_on_generated_plans_killed_between_episodes_resumes_exactly(tmp_path):
    """Every robot's plan and the draws after the checkpoint come back from its snapshot:
    the resumed run writes the rows of the run never killed, plan names included."""
    import csv
    import os

    from conftest import run_app

    args = ("mode=train", "budget=smoke", "threads=1", "env.floorplan=gen:rooms/train",
            "budget.frames=800", "budget.eval_every=200", "resume=true", "logger=none")  # fmt: skip

    def rows(out):
        with open(out / "episodes.csv") as f:
            return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in csv.DictReader(f)]

    whole = tmp_path / "whole"
    assert run_app(*args, f"hydra.run.dir={whole}").returncode == 0
    out = tmp_path / "killed"
    env = {**os.environ, "MAPEXPLORE_KILL_AFTER_CHECKPOINT": "400"}
    assert run_app(*args, f"hydra.run.dir={out}", env=env).returncode == -9
    done = run_app(*args, f"hydra.run.dir={out}")
    assert done.returncode == 0, done.stderr[-3000:]
    assert rows(out) == rows(whole)
    assert len({r["floorplan"] for r in rows(whole)}) > 2


def test_a_seed_draws_the_same_plans_however_long_the_episodes_ran():
    """Plan draws have their own random stream: noise drawn by longer or shorter episodes
    does not change which plans come next."""
    from mapexplore.envs.explore import RobotBatch, SimParams
    from mapexplore.sensors.lidar import LidarParams

    def plans(steps_per_episode: int) -> list[int]:
        sim = SimParams(lidar=LidarParams(noise_std=0.01))
        robots = RobotBatch(GeneratedPlans("rooms", "val"), 1, sim, "first", seed=3)
        seen = []
        for _ in range(4):
            robots.reset(np.array([0]))
            seen.append(int(robots.plan_ids[0]))
            for _ in range(steps_per_episode):
                robots.step(np.zeros((1, 2)))
        return seen

    assert plans(1) == plans(7)
    assert len(set(plans(1))) == 4
