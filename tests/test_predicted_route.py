"""Receding tours over a predicted plan (``analysis/predicted_plan_route.py``) and the
learned map completion they can plan over (``analysis/map_completion.py``)."""

from __future__ import annotations

import importlib.util
import sys
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
import torch

from mapexplore.agents.completion import Completion, choose
from mapexplore.agents.tour import TourParams, predicted, visibility
from mapexplore.slam.grid import FREE, OCCUPIED, UNKNOWN

from conftest import ROOT  # isort: skip


@pytest.fixture
def scripts(monkeypatch):
    """``analysis/predicted_plan_route.py`` and ``analysis/map_completion.py`` as modules,
    their siblings importable by name."""
    monkeypatch.syspath_prepend(str(ROOT / "analysis"))
    loaded = {}
    for name in ("map_completion", "predicted_plan_route"):
        spec = importlib.util.spec_from_file_location(name, ROOT / "analysis" / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        monkeypatch.setitem(sys.modules, name, module)
        spec.loader.exec_module(module)
        loaded[name] = module
    return SimpleNamespace(**loaded)


def _box(h: int = 40, w: int = 60):
    """A walled box, its right half unknown to the map."""
    wall = np.zeros((h, w), dtype=bool)
    wall[[0, -1], :] = wall[:, [0, -1]] = True
    free = ~wall
    truth = SimpleNamespace(free_mask=free, wall_mask=wall)
    ternary = np.full((h, w), UNKNOWN, dtype=np.int8)
    ternary[:, :20][free[:, :20]] = FREE
    ternary[:, :20][wall[:, :20]] = OCCUPIED
    return truth, ternary


def test_the_predicted_plan_takes_the_truth_within_the_horizon_and_no_further(scripts):
    truth, ternary = _box()
    grid = SimpleNamespace(resolution=0.05)
    plan0, pred0 = predicted(ternary, truth, 0.0, grid)
    assert (pred0 == ternary).all() and not (plan0.free_mask & (ternary == UNKNOWN)).any()
    plan, pred = predicted(ternary, truth, 0.5, grid)
    assert (pred[:, :20] == ternary[:, :20]).all()  # what the map knows stays
    assert pred[20, 29] == FREE and pred[20, 31] == UNKNOWN  # 10 cells = 0.5 m beyond it
    assert pred[0, 25] == OCCUPIED and plan.wall_mask[0, 25] and plan.clearance[1, 25] == 0.05
    plan_all, pred_all = predicted(ternary, truth, np.inf, grid)
    assert (plan_all.free_mask == truth.free_mask).all() and (pred_all != UNKNOWN).all()


def test_a_receding_tour_of_no_reach_is_nearest_frontier_and_one_over_the_plan_is_shorter(
    scripts,
):
    """Horizon 0 predicts nothing, so every decision is the nearest frontier's, step for
    step; over the whole true plan (at 2 m) the tour, planned afresh or kept, is shorter on
    the first `rooms` val plan, and each repeats its committed row."""
    ppr = scripts.predicted_plan_route
    rows = ppr.run("rooms", 1, [0.0, np.inf], 0.9, 0.25, 20, overrides=["env.lidar.max_range=2"])
    rows = rows.set_index("route")
    assert list(rows.index) == ["nearest", "horizon=0", "horizon=inf"]
    assert rows["success"].all()
    assert rows.loc["horizon=0", "path_m"] == rows.loc["nearest", "path_m"]
    assert rows.loc["horizon=0", "decisions"] == rows.loc["nearest", "decisions"]
    assert rows.loc["horizon=inf", "path_m"] < 0.9 * rows.loc["nearest", "path_m"]
    kept = ppr.run("rooms", 1, [np.inf], 0.9, 0.25, 20, overrides=["env.lidar.max_range=2"],
                   keep=True).set_index("route")  # fmt: skip
    assert list(kept.index) == ["nearest", "horizon=inf, kept"]
    assert kept.loc["horizon=inf, kept", "path_m"] < 0.9 * rows.loc["nearest", "path_m"]
    done = ROOT / "analysis/results/explorer/predicted_plan_route_range2/rooms/episodes.csv"
    done = pd.read_csv(done)
    done = done[done["floorplan"] == "gen:rooms/val/0"].set_index("route")
    for route in ("nearest", "horizon=inf"):
        assert rows.loc[route, "path_m"] == done.loc[route, "path_m"], route
    assert kept.loc["horizon=inf, kept", "path_m"] == done.loc["horizon=inf, kept", "path_m"]


def test_the_page_orders_routes_by_predictor_then_reach(scripts, tmp_path):
    ppr = scripts.predicted_plan_route
    rows = [("nearest", "a", 1, 10.0, 50), ("nearest", "b", 1, 20.0, 60),
            ("horizon=inf", "a", 1, 8.0, 5), ("horizon=inf", "b", 1, 16.0, 7),
            ("horizon=2", "a", 1, 9.0, 6), ("horizon=2", "b", 1, 20.0, 8),
            ("completion, horizon=2", "a", 1, 12.0, 9),
            ("completion, horizon=2", "b", 0, 0.0, 9),
            ("optimistic, horizon=1, kept", "a", 1, 10.0, 4),
            ("optimistic, horizon=1, kept", "b", 1, 20.0, 4),
            ("horizon=2, hold=0.1", "a", 1, 9.0, 6),
            ("horizon=2, hold=0.1", "b", 1, 18.0, 8),
            ("horizon=2, pruned", "a", 1, 9.0, 6), ("horizon=2, pruned", "b", 1, 17.0, 8),
            ("horizon=2, hold=0.1, pruned", "a", 1, 9.0, 6),
            ("horizon=2, hold=0.1, pruned", "b", 1, 16.0, 8)]  # fmt: skip
    episodes = pd.DataFrame(rows, columns=["route", "floorplan", "success", "path_m", "decisions"])
    text = ppr.page(episodes, "rooms", 0.9, 0.25, 20)
    table = [line for line in text.splitlines() if line.startswith("| ")][2:]
    assert [line.split(" |")[0] for line in table] == [
        "| horizon=2 m", "| horizon=2 m, hold=0.1", "| horizon=2 m, pruned",
        "| horizon=2 m, hold=0.1, pruned", "| horizon=inf m",
        "| completion, horizon=2 m", "| optimistic, horizon=1 m, kept",
    ]  # fmt: skip
    assert "| horizon=inf m | 2 | 2/2 | 0.800 (0.800–0.800) | 6 |" in text
    assert "| completion, horizon=2 m | 2 | 1/2 |" in text
    ppr.figure(episodes, "rooms", tmp_path / "ratios.png", (), ppr.tour_groups(episodes), "t")
    assert (tmp_path / "ratios.png").stat().st_size > 1000


def test_bad_arguments_are_one_line(scripts, tmp_path, capsys):
    for argv, says in [
        (["--horizon", "two"], "--horizon: comma-separated metres or inf"),
        (["--horizon", "-1"], "--horizon must be ≥ 0"),
        (["--cover", "0"], "--cover in (0, 1]"),
        (["--keep", "--hold", "0.1"], "a kept tour holds no stop"),
    ]:
        with pytest.raises(SystemExit):
            scripts.predicted_plan_route.main([*argv, "--out", str(tmp_path)])
        assert says in capsys.readouterr().err
    for argv, says in [
        (["collect", "--plans", "3", "--out", str(tmp_path)], "--plans: START:STOP"),
        (["fit", "--data", str(tmp_path / "none"), "--out", "x.pt"], "is not a folder"),
        (["fit", "--data", str(tmp_path), "--out", "x.pt", "--wall-weight", "0"],
         "--wall-weight must be > 0"),
        (["check", "--data", str(tmp_path), "--completion", "x.pt", "--wall-weights", "1",
          "-2"], "--wall-weights must be > 0"),
        (["check", "--data", str(tmp_path), "--completion", str(tmp_path / "x.pt")],
         "no collected maps"),
        (["collect", "--plans", "0:9:0", "--out", str(tmp_path)], "--plans: START:STOP[:STEP]"),
        (["collect", "--plans", "0:1", "--out", str(tmp_path / "maps"), "--set",
          "env.lidar.max_range=2"], "was made with --set (none), not env.lidar.max_range=2"),
    ]:  # fmt: skip
        (tmp_path / "maps").mkdir(exist_ok=True)
        (tmp_path / "maps" / "0.npz").write_bytes(b"")  # collected without --set
        with pytest.raises(SystemExit) as exc:
            scripts.map_completion.main(argv)
        assert says in capsys.readouterr().err + str(exc.value.code)


def test_coarse_cells_keep_walls_first_and_the_net_keeps_any_map_size(scripts):
    mc = scripts.map_completion
    fine = np.array([[FREE, OCCUPIED, UNKNOWN, UNKNOWN, FREE],
                     [FREE, FREE, UNKNOWN, FREE, UNKNOWN]], dtype=np.int8)  # fmt: skip
    assert mc.coarsen(fine, 2).tolist() == [[OCCUPIED, FREE, FREE]]
    truth = SimpleNamespace(free_mask=fine == FREE, wall_mask=fine == OCCUPIED)
    assert mc.truth_classes(truth, 2).tolist() == [[1, 0, 0]]
    y = torch.full((30, 40), -100)
    y[25, 35] = 1
    x = torch.arange(3 * 30 * 40).reshape(3, 30, 40)
    xc, yc = mc.crop(x, y, 8, np.random.default_rng(0))
    assert (
        yc.shape == (8, 8) and (yc == 1).sum() == 1 and (xc[:, yc == 1][:, 0] == x[:, 25, 35]).all()
    )
    net = mc.CompletionNet(width=4, depth=2)
    assert net(torch.zeros(2, 3, 13, 22)).shape == (2, 3, 13, 22)


def test_a_completion_learns_to_close_a_room_and_fills_a_map(scripts, tmp_path):
    """Fitted to maps of walled boxes, each known up to a random column, the completion
    predicts the unknown inside as free and the border as wall on a box it has not seen;
    the saved file loads as a :class:`Completion` that fills a fine map, and a kept tour
    over its prediction maps a `rooms` val plan."""
    mc = scripts.map_completion
    rng = np.random.default_rng(0)
    for i in range(12):
        h, w = rng.integers(14, 24, size=2)
        truth = np.zeros((h, w), dtype=np.int8)  # free
        truth[[0, -1], :] = truth[:, [0, -1]] = 1  # wall
        maps = []
        for _ in range(4):
            m = np.where(truth == 1, OCCUPIED, FREE).astype(np.int8)
            m[:, rng.integers(3, w - 3) :] = UNKNOWN
            maps.append(m)
        np.savez_compressed(tmp_path / f"{i}.npz", maps=np.stack(maps), truth=truth, factor=2)
    out = tmp_path / "completion.pt"
    mc.fit([tmp_path], out, epochs=30, seed=0, reach=3.0, width=8, depth=2, lr=3e-3, size=8)
    completion = Completion(out)
    plain, every = mc.check([tmp_path], out, [1.0, 1e12], 3.0)
    assert plain["accuracy"] > 0.8 and plain["precision_wall"] > 0.8, plain
    assert every["recall_wall"] == 1.0 and every["accuracy"] == pytest.approx(every["share_wall"])
    truth, ternary = _box(36, 44)  # fine cells; coarse 18 x 22
    classes = completion.classes(ternary)
    unknown = ternary == UNKNOWN
    right = (classes == np.where(truth.wall_mask, 1, 0))[unknown].mean()
    assert right > 0.9, right
    plan = completion(ternary)
    assert plan.free_mask.shape == ternary.shape and plan.free_mask[18, 30]
    rows = scripts.predicted_plan_route.run(
        "rooms", 1, [1.0], 0.9, 0.25, 20, overrides=["env.lidar.max_range=2"],
        predictors=("completion",), completion=out, keep=True,
    ).set_index("route")  # fmt: skip
    assert list(rows.index) == ["nearest", "completion completion, horizon=1, kept"]
    assert rows["success"].all()  # a tour over its prediction maps the plan to C
    assert rows["decisions"].iloc[1] < rows["decisions"].iloc[0]  # one per tour stop


def test_a_wall_weight_calls_a_wall_where_it_is_that_much_less_likely():
    logits = torch.log(torch.tensor([0.5, 0.2, 0.3]))[:, None, None].expand(3, 2, 2)
    assert (choose(logits) == 0).all() and (choose(logits, 2.0) == 0).all()
    assert (choose(logits, 2.6) == 1).all() and (choose(logits[None], 2.6) == 1).all()
    with pytest.raises(ValueError, match="wall_weight"):
        Completion("no-such-file.pt", wall_weight=0.0)
    with pytest.raises(ValueError, match="wall_weight"):
        TourParams(wall_weight=-1.0)


def test_the_compiled_visibility_is_the_ray_by_ray_one():
    """``mapexplore.agents.tour.visibility`` casts its rays in a compiled loop; each viewpoint's
    cells are those of casting every ray with numpy, up to its first wall cell."""
    import math

    rng = np.random.default_rng(1)
    wall = rng.random((50, 70)) < 0.04
    wall[[0, -1], :] = wall[:, [0, -1]] = True
    free = ~wall
    free[30:, 40:] = False  # a region neither free nor wall: seen through, never counted
    plan = SimpleNamespace(grid=SimpleNamespace(resolution=0.05), free_mask=free,
                           wall_mask=wall, clearance=np.ones(free.shape))  # fmt: skip
    where = np.zeros(free.shape, dtype=bool)
    where[:, :50] = True
    views, vis = visibility(plan, 0.25, 0.0, 1.0, rays=90, where=where)
    assert len(views) and (views[:, 1] < 50).all()
    angles = np.linspace(0.0, 2 * math.pi, 90, endpoint=False)
    radii = np.arange(0.0, 1.0, 0.025) / 0.05
    dr, dc = np.sin(angles)[:, None] * radii, np.cos(angles)[:, None] * radii
    for i, (r0, c0) in enumerate(views):
        r = np.clip(np.round(r0 + dr).astype(int), 0, 49)
        c = np.clip(np.round(c0 + dc).astype(int), 0, 69)
        seen = ~(np.cumsum(wall[r, c], axis=1) > 0) & free[r, c]
        cells = vis[i].indices.tolist()  # in the order the rays meet them, each once
        assert sorted(cells) == np.unique(r[seen] * 70 + c[seen]).tolist(), i
        assert (vis[i].data == 1.0).all()
