"""Readers for floor plans in the formats users already have.

* native YAML (``walls`` + ``starts``), see :mod:`mapexplore.floorplan.model`;
* ROS ``map_server`` maps: a ``map.yaml`` naming a PGM/PNG image, its ``resolution``, ``origin``,
  ``negate``, ``occupied_thresh`` and ``free_thresh``;
* HouseExpo JSON: the ``verts`` polygon of the house outline in metres.

Occupied (or unknown) pixels of a ROS map become wall segments with pymunk's own marching
squares (:func:`pymunk.autogeometry.march_hard`) followed by Douglas-Peucker simplification.
Imported plans take their starts from a sidecar ``<stem>.starts.yaml`` (``starts: {name: [x, y,
yaw]}``) when one exists, otherwise from free poses picked deterministically from the seed.
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import yaml

from mapexplore.floorplan.model import (
    DEFAULT_ROBOT_RADIUS,
    DEFAULT_WALL_THICKNESS,
    FloorPlan,
    FloorPlanError,
    Start,
    parse_plan_dict,
    parse_starts,
)
from mapexplore.floorplan.starts import auto_starts, starts_in

PLANS_DIR = Path(__file__).parent / "plans"


def builtin_names() -> list[str]:
    return sorted(p.stem for p in PLANS_DIR.glob("*.yaml"))


def load_floorplan(
    name_or_path: str | Path,
    *,
    seed: int = 0,
    robot_radius: float = DEFAULT_ROBOT_RADIUS,
    resolution: float = 0.05,
    num_auto_starts: int = 4,
) -> FloorPlan:
    """Load a built-in plan by name, or a native YAML, ROS map YAML or HouseExpo JSON file.

    Args:
        name_or_path: ``maze``, ``apartment``, ``apartment2``, a path, or a generated plan
            ``gen:FAMILY/SPLIT/INDEX`` (:mod:`mapexplore.floorplan.generate`), also by the
            name its episode rows give it, ``FAMILY-SPLIT-INDEX``.
        seed: Seed for picking starts of an imported plan that has no sidecar.
        robot_radius: Starts must be at least this far from every wall.
        resolution: Raster cell size in metres for the free area and the maps.
        num_auto_starts: How many starts to pick for an imported plan without a sidecar.

    Raises:
        FloorPlanError: naming the file and the problem.
    """
    from mapexplore.floorplan.generate import generated_key

    key = str(name_or_path)
    if generated_key(key) and not Path(key).expanduser().is_file():
        key = generated_key(key)  # an episode row's name of a generated plan
    if key.startswith("gen:"):
        return _generated(key)
    if key in builtin_names():
        path = PLANS_DIR / f"{key}.yaml"
    else:
        path = Path(key).expanduser()
        if not path.is_file():
            raise FloorPlanError(
                f"{key}: no such floor plan file, and not a built-in plan "
                f"(built-ins: {', '.join(builtin_names())})"
            )
    src = str(path)
    suffix = path.suffix.lower()
    if suffix in (".yaml", ".yml"):
        data = _read_yaml(path)
        if isinstance(data, dict) and "image" in data:
            plan = _from_ros(path, data, seed, robot_radius, resolution, num_auto_starts)
        else:
            plan = parse_plan_dict(data, src, resolution)
    elif suffix == ".json":
        plan = _from_houseexpo(path, seed, robot_radius, resolution, num_auto_starts)
    else:
        raise FloorPlanError(
            f"{src}: unknown floor plan format {suffix!r}; expected .yaml (native or ROS "
            "map_server) or .json (HouseExpo)"
        )
    return plan.validate(robot_radius)


def _generated(key: str) -> FloorPlan:
    """``gen:FAMILY/SPLIT/INDEX``: plan ``INDEX`` of a generated family's split."""
    from mapexplore.floorplan.generate import generate

    parts = key.removeprefix("gen:").split("/")
    if len(parts) != 3 or not parts[2].isdigit():
        raise FloorPlanError(
            f"{key}: a generated plan is gen:FAMILY/SPLIT/INDEX, e.g. gen:rooms/test/17 "
            "(or gen:FAMILY/SPLIT for a fresh plan at every reset, in env.floorplan)"
        )
    return generate(parts[0], parts[1], int(parts[2]))


def _read_yaml(path: Path) -> object:
    try:
        return yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise FloorPlanError(f"{path}: cannot read file ({exc})") from exc
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise FloorPlanError(f"{path}: malformed YAML{where}: {problem}") from exc


# --------------------------------------------------------------------------- ROS map_server
def _from_ros(
    path: Path, meta: dict, seed: int, radius: float, resolution: float, n_auto: int
) -> FloorPlan:
    src = str(path)
    for key in ("image", "resolution", "origin"):
        if key not in meta:
            raise FloorPlanError(f"{src}: ROS map YAML lacks key {key!r}")
    try:
        res = float(meta["resolution"])
        origin = [float(v) for v in meta["origin"]][:2]
        negate = int(meta.get("negate", 0))
        occ_t = float(meta.get("occupied_thresh", 0.65))
        free_t = float(meta.get("free_thresh", 0.196))
    except (TypeError, ValueError) as exc:
        raise FloorPlanError(f"{src}: malformed ROS map value ({exc})") from exc
    if res <= 0 or len(origin) != 2:
        raise FloorPlanError(f"{src}: 'resolution' must be positive and 'origin' [x, y, yaw]")
    image_path = (path.parent / str(meta["image"])).resolve()
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(image_path) as im:
            pixels = np.asarray(im.convert("L"), dtype=np.float64)
    except (OSError, UnidentifiedImageError, ValueError, SyntaxError) as exc:  # bad headers
        raise FloorPlanError(f"{src}: cannot read map image {image_path} ({exc})") from exc
    occ = pixels / 255.0 if negate else (255.0 - pixels) / 255.0
    free = occ < free_t  # occupied (> occupied_thresh) and unknown pixels are both solid
    if not 0 <= free_t <= occ_t <= 1:
        raise FloorPlanError(f"{src}: need 0 <= free_thresh <= occupied_thresh <= 1")
    if not free.any():
        raise FloorPlanError(f"{src}: zero free area: no pixel of {image_path.name} is free")
    walls = _contours_to_walls(~free, res, origin)
    if len(walls) == 0:
        raise FloorPlanError(f"{src}: the map image has no free pixels bounded by walls")
    thickness = float(meta.get("wall_thickness", DEFAULT_WALL_THICKNESS))
    starts = _sidecar_or_auto_starts(path, meta, walls, thickness, seed, radius, resolution, n_auto)
    return FloorPlan(path.stem, walls, starts, thickness, src, resolution, {"format": "ros"})


def _contours_to_walls(solid: np.ndarray, res: float, origin: list[float]) -> np.ndarray:
    """Trace the boundary of ``solid`` pixels into simplified wall segments (metres)."""
    import pymunk
    from pymunk.autogeometry import march_hard, simplify_curves

    padded = np.pad(solid, 1, constant_values=True)
    h, w = padded.shape

    def sample(point: tuple[float, float]) -> float:
        return float(padded[int(round(point[1])), int(round(point[0]))])

    lines = march_hard(pymunk.BB(0, 0, w - 1, h - 1), w, h, 0.5, sample)
    rows = padded.shape[0] - 2  # image height without padding
    segs = []
    for line in lines:
        pts = simplify_curves(line, 0.75)
        for a, b in itertools.pairwise(pts):
            # padded pixel (px, py) -> image pixel (px-1, py-1); image row 0 is the top.
            ax, ay = origin[0] + (a[0] - 0.5) * res, origin[1] + (rows - a[1] + 0.5) * res
            bx, by = origin[0] + (b[0] - 0.5) * res, origin[1] + (rows - b[1] + 0.5) * res
            if math.hypot(bx - ax, by - ay) > 1e-9:
                segs.append([ax, ay, bx, by])
    return np.asarray(segs, dtype=np.float64).reshape(-1, 4)


# --------------------------------------------------------------------------- HouseExpo
def _from_houseexpo(
    path: Path, seed: int, radius: float, resolution: float, n_auto: int
) -> FloorPlan:
    src = str(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise FloorPlanError(f"{src}: cannot read file ({exc})") from exc
    except json.JSONDecodeError as exc:
        raise FloorPlanError(f"{src}: malformed JSON ({exc})") from exc
    if not isinstance(data, dict) or "verts" not in data:
        raise FloorPlanError(f"{src}: HouseExpo JSON lacks key 'verts'")
    try:
        verts = np.asarray(data["verts"], dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise FloorPlanError(f"{src}: 'verts' must be a list of [x, y]") from exc
    if verts.ndim != 2 or verts.shape[1] != 2 or len(verts) < 3:
        raise FloorPlanError(f"{src}: 'verts' must be a polygon of at least 3 [x, y] points")
    walls = np.concatenate([verts, np.roll(verts, -1, axis=0)], axis=1)
    walls = walls[np.hypot(walls[:, 2] - walls[:, 0], walls[:, 3] - walls[:, 1]) > 1e-9]
    name = str(data.get("id", path.stem))
    meta = {"format": "houseexpo", "room_category": data.get("room_category", {})}
    starts = _sidecar_or_auto_starts(
        path, data, walls, DEFAULT_WALL_THICKNESS, seed, radius, resolution, n_auto
    )
    return FloorPlan(name, walls, starts, DEFAULT_WALL_THICKNESS, src, resolution, meta)


# --------------------------------------------------------------------------- starts
def _sidecar_or_auto_starts(
    path: Path,
    meta: dict,
    walls: np.ndarray,
    thickness: float,
    seed: int,
    radius: float,
    resolution: float,
    n_auto: int,
) -> tuple[Start, ...]:
    sidecar = path.with_name(f"{path.stem}.starts.yaml")
    if sidecar.is_file():
        data = _read_yaml(sidecar)
        if not isinstance(data, dict) or "starts" not in data:
            raise FloorPlanError(f"{sidecar}: expected a mapping with key 'starts'")
        return parse_starts(data["starts"], str(sidecar))
    if "starts" in meta:
        return parse_starts(meta["starts"], str(path))
    return auto_starts(walls, thickness, n_auto, seed, radius, resolution, str(path))


__all__ = ["auto_starts", "builtin_names", "load_floorplan", "starts_in"]
