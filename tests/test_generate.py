"""The plan generator: pure functions of their id, disjoint splits, validated draws."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from mapexplore.errors import FloorPlanError
from mapexplore.floorplan import load_floorplan
from mapexplore.floorplan.generate import (
    AREA,
    FAMILIES,
    SPLITS,
    GenParams,
    check,
    generate,
    layout_hash,
)
from mapexplore.floorplan.model import FloorPlan, Start


@pytest.mark.parametrize("family", FAMILIES)
def test_the_same_id_gives_the_same_walls(family):
    a, b = generate(family, "test", 17), generate(family, "test", 17)
    assert np.array_equal(a.walls, b.walls) and a.starts == b.starts
    assert layout_hash(a.walls) == a.meta["layout_hash"]
    assert layout_hash(generate(family, "test", 18).walls) != a.meta["layout_hash"]
    cluttered = generate(family, "test", 17, GenParams(clutter=0.6))
    assert np.array_equal(
        cluttered.walls, generate(family, "test", 17, GenParams(clutter=0.6)).walls
    )


@pytest.mark.parametrize("family", FAMILIES)
def test_splits_are_disjoint_and_every_plan_is_valid(family):
    low, high = AREA[family]
    hashes = {}
    for split in SPLITS:
        plans = [generate(family, split, i) for i in range(40)]
        for p in plans:
            assert check(p, low, high) is None, p.name
            assert low <= p.free_area_m2 <= high
        hashes[split] = {p.meta["layout_hash"] for p in plans}
        assert len(hashes[split]) == len(plans)  # no two plans alike within a split
    for i, s in enumerate(SPLITS):
        for t in SPLITS[i + 1 :]:
            assert not hashes[s] & hashes[t], (s, t)


def _room(x0: float, w: float = 4.0) -> list[list[float]]:
    return [[x0, 0, x0 + w, 0], [x0 + w, 0, x0 + w, 4], [x0 + w, 4, x0, 4], [x0, 4, x0, 0]]


def test_validation_rejects_open_and_disconnected_plans():
    start = (Start("s", 2.0, 2.0, 0.0),)
    closed = FloorPlan("closed", np.array(_room(0.0)), start)
    assert check(closed, 1.0, 100.0) is None
    open_room = FloorPlan("open", np.array(_room(0.0)[:3]), start)
    assert "leak" in check(open_room, 1.0, 100.0) or "open" in check(open_room, 1.0, 100.0)
    two = FloorPlan("two", np.array(_room(0.0) + _room(5.0)), start)
    assert check(two, 1.0, 100.0) == "the enclosed free space is not one connected region"
    assert "outside 30–80" in check(closed, 30.0, 80.0)


def test_bad_generator_arguments_are_clear():
    with pytest.raises(FloorPlanError, match="unknown plan family 'caves'"):
        generate("caves")
    with pytest.raises(FloorPlanError, match="unknown split 'dev'"):
        generate("rooms", "dev")
    with pytest.raises(FloorPlanError, match="gen:FAMILY/SPLIT/INDEX"):
        load_floorplan("gen:rooms/test")


def test_clutter_places_solid_furniture():
    bare, cluttered = (
        generate("rooms", "val", 3),
        generate("rooms", "val", 3, GenParams(clutter=1.0)),
    )
    assert len(cluttered.walls) > len(bare.walls) or cluttered.free_area_m2 < bare.free_area_m2


def test_cli_generates_one_plan_a_set_with_a_contact_sheet_and_ros_maps(tmp_path, capsys):
    from mapexplore.floorplan.__main__ import main as cli

    one = tmp_path / "plan.yaml"
    assert cli(["generate", "rooms", "--split", "test", "--index", "17", "--out", str(one)]) == 0
    plan = load_floorplan(str(one))
    assert np.allclose(plan.walls, generate("rooms", "test", 17).walls, atol=1e-4)
    assert yaml.safe_load(one.read_text())["meta"]["layout_hash"]
    out = tmp_path / "set"
    args = ["generate", "dungeon", "--split", "val", "--count", "3", "--ros", "--out", str(out)]
    assert cli(args) == 0
    assert (out / "contact_sheet.png").is_file() and len(list(out.glob("*.yaml"))) == 3
    ros = load_floorplan(str(out / "ros" / "dungeon-val-0.yaml"))
    assert ros.starts[0].name == "start"
    assert (
        abs(ros.free_area_m2 - generate("dungeon", "val", 0).free_area_m2) < 0.1 * ros.free_area_m2
    )
    capsys.readouterr()
    assert cli(["info", "gen:rooms/test/17", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["name"] == "rooms-test-17"
    assert cli(["render", "gen:dungeon/test/2", str(tmp_path / "d.png")]) == 0


def test_a_generated_plan_is_a_plan_source_for_the_env():
    from hydra import compose, initialize_config_dir

    from mapexplore.__main__ import CONFIG_PATH
    from mapexplore.envs.factory import make_env

    with initialize_config_dir(config_dir=CONFIG_PATH, version_base="1.3"):
        cfg = compose("config", overrides=["env.floorplan=gen:rooms/test/5", "budget=smoke"])
    td = make_env(cfg).rollout(5)
    assert td["next", "map_completeness"].max() > 0
