from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import yaml
from conftest import room_walls, write_pgm, write_plan

from mapexplore.floorplan import FloorPlanError, builtin_names, load_floorplan
from mapexplore.floorplan.__main__ import main as cli

THESIS_AREAS = {"maze": 22.0, "apartment": 65.0, "apartment2": 68.5}


@pytest.mark.parametrize("name", sorted(THESIS_AREAS))
def test_builtin_area_matches_thesis(name):
    plan = load_floorplan(name)
    assert plan.free_area_m2 == pytest.approx(THESIS_AREAS[name], rel=0.03)
    assert len(plan.starts) == 4
    assert len({s.name for s in plan.starts}) == 4


def test_builtins_listed():
    assert set(THESIS_AREAS) <= set(builtin_names())


def test_maze_start_room_is_two_by_two_and_a_half(maze):
    # The start room is the region reachable from 'entrance' when the 0.6 m exit is closed.
    walls = np.vstack([maze.walls, [[2.0, 1.9, 2.0, 2.5]]])
    from mapexplore.floorplan.model import FloorPlan

    closed = FloorPlan("closed", walls, (maze.start("entrance"),))
    assert closed.free_area_m2 == pytest.approx(2.0 * 2.5, rel=0.05)


def test_native_room_area(tmp_path):
    path = write_plan(
        tmp_path / "room.yaml",
        {
            "name": "room",
            "walls": room_walls(4.0, 3.0),
            "wall_thickness": 0.1,
            "starts": {"a": [1.0, 1.0, 0.0]},
        },
    )
    plan = load_floorplan(path)
    assert plan.name == "room"
    assert plan.free_area_m2 == pytest.approx(3.9 * 2.9, rel=0.01)


def test_free_area_is_only_what_is_reachable(tmp_path):
    # A sealed 1 x 1 m closet inside the room is not free space.
    walls = [*room_walls(4.0, 3.0), [3, 2, 4, 2], [3, 2, 3, 3]]
    path = write_plan(tmp_path / "closet.yaml", {"walls": walls, "starts": {"a": [1, 1, 0]}})
    plan = load_floorplan(path)
    assert plan.free_area_m2 == pytest.approx(3.95 * 2.95 - 1.0, rel=0.02)


def _bad(tmp_path, data, match):
    path = write_plan(tmp_path / "bad.yaml", data)
    with pytest.raises(FloorPlanError, match=match) as err:
        load_floorplan(path)
    assert "bad.yaml" in str(err.value)


def test_bad_missing_key(tmp_path):
    _bad(tmp_path, {"walls": room_walls(3, 3)}, "missing key.*'starts'")


def test_bad_malformed_walls(tmp_path):
    _bad(tmp_path, {"walls": [[0, 0, 1]], "starts": {"a": [1, 1, 0]}}, r"'walls' must be")


def test_bad_malformed_start(tmp_path):
    _bad(tmp_path, {"walls": room_walls(3, 3), "starts": {"a": [1, 1]}}, r"start 'a' must be")


def test_bad_start_in_wall(tmp_path):
    _bad(tmp_path, {"walls": room_walls(3, 3), "starts": {"a": [0.0, 1.5, 0]}}, "inside a wall")


def test_bad_start_too_close_to_wall(tmp_path):
    _bad(
        tmp_path,
        {"walls": room_walls(3, 3), "starts": {"a": [0.1, 1.5, 0]}},
        r"0\.075 m from a wall.*robot radius",
    )


def test_bad_start_outside(tmp_path):
    _bad(tmp_path, {"walls": room_walls(3, 3), "starts": {"a": [5.0, 1.5, 0]}}, "outside the plan")


def test_bad_open_outer_wall(tmp_path):
    walls = room_walls(3, 3)[:3]  # west wall missing
    _bad(tmp_path, {"walls": walls, "starts": {"a": [1.5, 1.5, 0]}}, "leaks out of the drawing")


def test_bad_yaml(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("walls: [[0, 0\n")
    with pytest.raises(FloorPlanError, match="malformed YAML at line 2, column 1: expected"):
        load_floorplan(path)


def test_unknown_name():
    with pytest.raises(FloorPlanError, match=r"not a built-in plan.*maze"):
        load_floorplan("no_such_plan")


# ----------------------------------------------------------------------------- ROS maps
def _ros_map(tmp_path, img, **meta):
    write_pgm(tmp_path / "map.pgm", img)
    data = {
        "image": "map.pgm",
        "resolution": 0.05,
        "origin": [-1.0, -2.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
        **meta,
    }
    (tmp_path / "map.yaml").write_text(yaml.safe_dump(data))
    return tmp_path / "map.yaml"


def _room_image(h=80, w=100, border=3):
    img = np.zeros((h, w), dtype=np.uint8)  # occupied
    img[border:-border, border:-border] = 254  # free
    return img


def test_ros_map_area_and_auto_starts(tmp_path):
    path = _ros_map(tmp_path, _room_image())
    plan = load_floorplan(path, seed=3)
    # 94 x 74 free pixels; walls of 0.05 m centred on the boundary take 0.025 m of each side.
    expected = (94 * 0.05 - 0.05) * (74 * 0.05 - 0.05)
    assert plan.free_area_m2 == pytest.approx(expected, rel=0.03)
    xmin, ymin, _xmax, _ymax = plan.bounds
    assert xmin == pytest.approx(-1.0 + 3 * 0.05, abs=0.06)
    assert ymin == pytest.approx(-2.0 + 3 * 0.05, abs=0.06)
    assert len(plan.starts) == 4
    assert load_floorplan(path, seed=3).starts == plan.starts  # deterministic from the seed
    assert load_floorplan(path, seed=4).starts != plan.starts


def test_ros_map_with_obstacle_and_sidecar(tmp_path):
    img = _room_image()
    img[30:50, 40:60] = 0  # a 1 x 1 m pillar
    path = _ros_map(tmp_path, img)
    (tmp_path / "map.starts.yaml").write_text("starts:\n  door: [0.0, -1.0, 0.0]\n")
    plan = load_floorplan(path)
    assert [s.name for s in plan.starts] == ["door"]
    expected = (94 * 0.05 - 0.05) * (74 * 0.05 - 0.05) - (1.0 + 0.05) ** 2
    assert plan.free_area_m2 == pytest.approx(expected, rel=0.03)


def test_ros_map_negate_and_png(tmp_path):
    from PIL import Image

    img = 255 - _room_image()  # negate: 255 means occupied
    Image.fromarray(img).save(tmp_path / "map.png")
    data = {
        "image": "map.png",
        "resolution": 0.05,
        "origin": [0, 0, 0],
        "negate": 1,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    (tmp_path / "m.yaml").write_text(yaml.safe_dump(data))
    plan = load_floorplan(tmp_path / "m.yaml")
    assert plan.free_area_m2 == pytest.approx((94 * 0.05 - 0.05) * (74 * 0.05 - 0.05), rel=0.03)


def test_ros_map_unreadable_image(tmp_path):
    (tmp_path / "map.pgm").write_bytes(b"not an image")
    (tmp_path / "map.yaml").write_text("image: map.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    with pytest.raises(FloorPlanError, match="cannot read map image"):
        load_floorplan(tmp_path / "map.yaml")


def test_ros_map_zero_free_area(tmp_path):
    path = _ros_map(tmp_path, np.zeros((20, 20), dtype=np.uint8))
    with pytest.raises(FloorPlanError, match="zero free area"):
        load_floorplan(path)


def test_ros_map_missing_key(tmp_path):
    (tmp_path / "map.yaml").write_text("image: map.pgm\norigin: [0, 0, 0]\n")
    with pytest.raises(FloorPlanError, match="lacks key 'resolution'"):
        load_floorplan(tmp_path / "map.yaml")


# ----------------------------------------------------------------------------- HouseExpo
def test_houseexpo_l_shape(tmp_path):
    verts = [[0, 0], [6, 0], [6, 3], [3, 3], [3, 5], [0, 5]]
    data = {
        "id": "house1",
        "room_num": 2,
        "bbox": {"min": [0, 0], "max": [6, 5]},
        "verts": verts,
        "room_category": {"bedroom": [[0, 0, 3, 5]]},
    }
    path = tmp_path / "house1.json"
    path.write_text(json.dumps(data))
    plan = load_floorplan(path, seed=0)
    assert plan.name == "house1"
    expected = 6 * 3 + 3 * 2 - 0.025 * (6 + 3 + 3 + 2 + 3 + 5)  # minus half walls inside
    assert plan.free_area_m2 == pytest.approx(expected, rel=0.02)
    assert plan.meta["room_category"] == data["room_category"]
    assert len(plan.starts) == 4


def test_houseexpo_malformed(tmp_path):
    path = tmp_path / "h.json"
    path.write_text(json.dumps({"verts": [[0, 0], [1, 1]]}))
    with pytest.raises(FloorPlanError, match="polygon of at least 3"):
        load_floorplan(path)


# ----------------------------------------------------------------------------- CLI
def test_cli_info_json(capsys):
    assert cli(["info", "apartment", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert {"name", "free_area_m2", "bounds", "starts"} <= set(info)
    assert info["name"] == "apartment"
    assert info["free_area_m2"] == pytest.approx(65.0, rel=0.03)
    assert len(info["starts"]) == 4 and len(info["bounds"]) == 4


def test_cli_render(tmp_path):
    out = tmp_path / "maze.png"
    assert cli(["render", "maze", str(out)]) == 0
    from PIL import Image

    with Image.open(out) as im:
        assert im.size[0] > 100 and im.size[1] > 50


def test_cli_bad_plan_is_one_line_error(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "mapexplore.floorplan", "info", "nope.yaml"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    assert proc.stderr.startswith("error: nope.yaml: no such floor plan file")
    assert "Traceback" not in proc.stderr
