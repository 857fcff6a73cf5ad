"""Floor plans by the thousand: seeded procedural families with disjoint splits.

A plan is a pure function of ``(family, parameters, split, index)``: the seed of every draw
is a :class:`numpy.random.SeedSequence` of the family, the split, the index, the parameters
and the attempt. Splits are disjoint by construction (their seeds never meet) and a test
checks it by a layout hash (:func:`layout_hash`). Every draw is validated — the outer wall
is closed, the enclosed free space is one connected region, the start has clearance — and a
rejected draw is redrawn with the next attempt, deterministically.

Families:

* ``rooms``: an apartment or office. A rectangle, or an L-shape, split recursively (BSP)
  into rooms joined by doors 0.7–1.0 m wide; the first split is a corridor (two walls
  1.0–1.4 m apart, a door in each) with probability ``corridor_prob``. Free area 20–150 m².
* ``dungeon``: rooms 2–5 m across on a coarse lattice of 6 m cells, joined along a random
  spanning tree of the lattice by straight corridors 0.8–1.2 m wide. Free area 30–80 m².

Both take ``clutter`` (0 to 1): solid boxes and columns standing in the rooms as furniture.
"""

from __future__ import annotations

import hashlib
import math
import re
import zlib
from dataclasses import asdict, dataclass

import numpy as np
from scipy import ndimage

from mapexplore.errors import FloorPlanError
from mapexplore.floorplan.model import DEFAULT_WALL_THICKNESS, FloorPlan, Start
from mapexplore.floorplan.starts import starts_in

SPLITS = ("train", "val", "test")
FAMILIES = ("rooms", "dungeon")
#: Draws tried for one plan before giving up (a rejected draw is redrawn).
MAX_ATTEMPTS = 50
T = DEFAULT_WALL_THICKNESS


@dataclass(frozen=True)
class GenParams:
    """Knobs of the generator (the defaults are the benchmark's).

    Args:
        clutter: 0 (none) to 1: boxes and columns per 10 m² of room.
        corridor_prob: ``rooms``: chance that the first split is a corridor.
        l_shape_prob: ``rooms``: chance of an L-shaped outline.
        min_room: ``rooms``: smallest room side (m) a split may leave.
        door: Door width range (m).
    """

    clutter: float = 0.0
    corridor_prob: float = 0.5
    l_shape_prob: float = 0.4
    min_room: float = 2.4
    door: tuple[float, float] = (0.7, 1.0)


#: The name of a generated plan: ``FAMILY-SPLIT-INDEX``.
GENERATED_NAME = re.compile(rf"^({'|'.join(FAMILIES)})-({'|'.join(SPLITS)})-(\d+)$")


def generated_key(name: str) -> str | None:
    """``gen:FAMILY/SPLIT/INDEX`` for a generated plan's name (``rooms-test-17``), else
    ``None``: episode rows name generated plans so, and this loads them back."""
    m = GENERATED_NAME.match(str(name))
    return f"gen:{m[1]}/{m[2]}/{m[3]}" if m else None


def _seed(family: str, split: str, index: int, params: GenParams, attempt: int):
    knobs = zlib.crc32(repr(sorted(asdict(params).items())).encode())
    ids = (FAMILIES.index(family), SPLITS.index(split), index, knobs, attempt)
    return np.random.default_rng(np.random.SeedSequence([0x6D617065, *ids]))


def layout_hash(walls: np.ndarray) -> str:
    """A hash of a plan's walls (rounded to the millimetre, in a canonical order)."""
    w = np.round(np.asarray(walls, dtype=np.float64), 3)
    w = np.where((w[:, :2] > w[:, 2:]).any(axis=1, keepdims=True), w[:, [2, 3, 0, 1]], w)
    w = w[np.lexsort(w.T[::-1])]
    return hashlib.sha1(w.tobytes()).hexdigest()[:16]


# --------------------------------------------------------------------------- walls
def _wall_with_door(a: tuple, b: tuple, rng, door: tuple[float, float]) -> list[list[float]]:
    """The segment a→b (axis-aligned) with one door gap, away from its ends."""
    (x0, y0), (x1, y1) = a, b
    length = math.hypot(x1 - x0, y1 - y0)
    width = rng.uniform(*door) + T  # the opening between the square caps is ``width - T``
    if length < width + 0.6:
        return [[x0, y0, x1, y1]]
    start = rng.uniform(0.3, length - width - 0.3)
    ux, uy = (x1 - x0) / length, (y1 - y0) / length
    g0, g1 = start, start + width
    return [
        [x0, y0, x0 + ux * g0, y0 + uy * g0],
        [x0 + ux * g1, y0 + uy * g1, x1, y1],
    ]


def _bsp(rect, rng, p: GenParams, walls: list, leaves: list, depth: int = 0) -> None:
    """Split ``rect`` (x0, y0, x1, y1) recursively with walls that each hold a door."""
    x0, y0, x1, y1 = rect
    w, h = x1 - x0, y1 - y0
    can_x, can_y = w >= 2 * p.min_room, h >= 2 * p.min_room
    if not (can_x or can_y) or (depth > 0 and rng.random() < 0.15):
        leaves.append(rect)
        return
    vertical = can_x and (not can_y or rng.random() < w / (w + h))
    size = w if vertical else h
    corridor = depth == 0 and rng.random() < p.corridor_prob and size >= 2 * p.min_room + 1.4
    gap = rng.uniform(1.0, 1.4) if corridor else 0.0
    cut = rng.uniform(p.min_room, size - p.min_room - gap)
    for offset in (0.0, gap) if corridor else (0.0,):
        c = (x0 if vertical else y0) + cut + offset
        a, b = ((c, y0), (c, y1)) if vertical else ((x0, c), (x1, c))
        walls += _wall_with_door(a, b, rng, p.door)
    c = (x0 if vertical else y0) + cut
    first = (x0, y0, c, y1) if vertical else (x0, y0, x1, c)
    second = (c + gap, y0, x1, y1) if vertical else (x0, c + gap, x1, y1)
    _bsp(first, rng, p, walls, leaves, depth + 1)
    _bsp(second, rng, p, walls, leaves, depth + 1)


def _clutter(leaves: list, rng, p: GenParams) -> list[list[float]]:
    """Solid boxes (0.3–0.8 m) and columns (0.2–0.3 m) in rooms, kept off the walls."""
    walls = []
    for x0, y0, x1, y1 in leaves:
        area = (x1 - x0) * (y1 - y0)
        for _ in range(rng.poisson(p.clutter * area / 10.0)):
            side = rng.uniform(0.3, 0.8) if rng.random() < 0.6 else rng.uniform(0.2, 0.3)
            margin = 0.7  # a robot passes between the furniture and the walls
            if x1 - x0 < side + 2 * margin or y1 - y0 < side + 2 * margin:
                continue
            bx = rng.uniform(x0 + margin, x1 - margin - side)
            by = rng.uniform(y0 + margin, y1 - margin - side)
            n = max(2, round(side / T) + 1)  # parallel walls one thickness apart: solid
            walls += [[bx, y, bx + side, y] for y in np.linspace(by, by + side, n)]
    return walls


def _rooms(rng, p: GenParams) -> tuple[list, list]:
    w, h = rng.uniform(4.5, 13.0), rng.uniform(4.5, 11.5)
    walls: list = []
    leaves: list = []
    if rng.random() < p.l_shape_prob:  # an L: the top-right corner cut away
        cw, ch = rng.uniform(0.3, 0.5) * w, rng.uniform(0.3, 0.5) * h
        outline = [(0, 0), (w, 0), (w, h - ch), (w - cw, h - ch), (w - cw, h), (0, h)]
        walls += [[*outline[i], *outline[(i + 1) % 6]] for i in range(6)]
        walls += _wall_with_door((0, h - ch), (w - cw, h - ch), rng, p.door)
        _bsp((0, 0, w, h - ch), rng, p, walls, leaves)
        _bsp((0, h - ch, w - cw, h), rng, p, walls, leaves)
    else:
        walls += [[0, 0, w, 0], [w, 0, w, h], [w, h, 0, h], [0, h, 0, 0]]
        _bsp((0, 0, w, h), rng, p, walls, leaves)
    return walls, leaves


def _boundary_walls(free: np.ndarray, res: float) -> list[list[float]]:
    """Axis-aligned wall segments along every edge between free and solid cells, merged
    into maximal runs."""
    padded = np.pad(free, 1)
    walls = []
    horizontal = padded[1:, 1:-1] != padded[:-1, 1:-1]  # (rows + 1, cols): edge below row r
    vertical = (padded[1:-1, 1:] != padded[1:-1, :-1]).T  # (cols + 1, rows): edge left of col c
    for edges, is_h in ((horizontal, True), (vertical, False)):
        d = np.diff(np.pad(edges, ((0, 0), (1, 1))).astype(np.int8), axis=1)
        (lines, s), (_, e) = np.nonzero(d == 1), np.nonzero(d == -1)  # paired in order
        lo, hi, at = s * res, e * res, lines * res
        cols = (lo, at, hi, at) if is_h else (at, lo, at, hi)
        walls += np.stack(cols, axis=1).tolist()
    return walls


def _dungeon(rng, p: GenParams) -> tuple[list, list]:
    cell, res = 6.0, 0.1
    nx, ny = int(rng.integers(2, 4)), int(rng.integers(2, 4))
    chosen = [(i, j) for i in range(nx) for j in range(ny) if rng.random() < 0.8]
    if len(chosen) < 2:
        chosen = [(0, 0), (1, 0)]
    rooms = {}
    for i, j in chosen:
        rw, rh = rng.uniform(2.0, 5.0), rng.uniform(2.0, 5.0)
        cx = i * cell + rng.uniform(rw / 2 + 0.4, cell - rw / 2 - 0.4)
        cy = j * cell + rng.uniform(rh / 2 + 0.4, cell - rh / 2 - 0.4)
        rooms[(i, j)] = (cx - rw / 2, cy - rh / 2, cx + rw / 2, cy + rh / 2)
    free = np.zeros((round(ny * cell / res), round(nx * cell / res)), dtype=bool)

    def carve(x0, y0, x1, y1):
        free[round(y0 / res) : round(y1 / res), round(x0 / res) : round(x1 / res)] = True

    for r in rooms.values():
        carve(*r)
    # a random spanning tree over the chosen lattice cells (Prim's, random weights)
    seen, edges = {chosen[0]}, []
    while len(seen) < len(chosen):
        frontier = [(a, b) for a in seen for b in chosen if b not in seen
                    and abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1]  # fmt: skip
        if not frontier:
            break  # the rest is not adjacent to the tree: left out (not carved)
        a, b = frontier[int(rng.integers(len(frontier)))]
        seen.add(b)
        edges.append((a, b))
    for a, b in edges:
        (ax0, ay0, ax1, ay1), (bx0, by0, bx1, by1) = rooms[a], rooms[b]
        width = rng.uniform(0.8, 1.2)
        if a[1] == b[1]:  # side by side: a horizontal corridor where the rooms overlap in y
            lo, hi = max(ay0, by0), min(ay1, by1)
            y = rng.uniform(lo, hi - width) if hi - lo > width else (ay0 + ay1) / 2 - width / 2
            x0, x1 = min(ax1, bx1), max(ax0, bx0)
            carve(min(ax0, bx0) + 0.5, y, max(ax1, bx1) - 0.5, y + width)
            if hi - lo <= width:  # no overlap: a dog-leg through the lattice line
                carve(x0, min(ay0, by0), x1, max(ay1, by1))
        else:
            lo, hi = max(ax0, bx0), min(ax1, bx1)
            x = rng.uniform(lo, hi - width) if hi - lo > width else (ax0 + ax1) / 2 - width / 2
            carve(x, min(ay0, by0) + 0.5, x + width, max(ay1, by1) - 0.5)
    kept = [rooms[c] for c in seen]
    free[:, :] &= _component_of(free, kept[0], res)
    walls = _boundary_walls(free, res)
    return walls, kept


def _component_of(free: np.ndarray, rect, res: float) -> np.ndarray:
    labels, _ = ndimage.label(free)
    x0, y0, x1, y1 = rect
    lab = labels[round((y0 + y1) / 2 / res), round((x0 + x1) / 2 / res)]
    return labels == lab


# --------------------------------------------------------------------------- validation
def _connected(plan: FloorPlan) -> bool:
    """One enclosed free region (the walls are closed, and no room is cut off)."""
    _, count, border = plan.regions
    return count - len(set(border.tolist()) - {0}) == 1


def check(plan: FloorPlan, low: float, high: float) -> str | None:
    """Why ``plan`` is rejected (``None`` if it is not): open, disconnected, out of its
    family's area range, or without a start with clearance."""
    try:
        plan.validate()
    except FloorPlanError as exc:
        return str(exc)
    if not _connected(plan):
        return "the enclosed free space is not one connected region"
    if not low <= plan.free_area_m2 <= high:
        return f"free area {plan.free_area_m2:.1f} m² outside {low:g}–{high:g}"
    return None


AREA = {"rooms": (20.0, 150.0), "dungeon": (30.0, 80.0)}
#: The largest wall coordinates ``(x, y)`` a family draws (every plan starts at the origin):
#: the frame of a ``gen:FAMILY/SPLIT`` source.
EXTENT = {"rooms": (13.0, 11.5), "dungeon": (18.0, 18.0)}
BUILD = {"rooms": _rooms, "dungeon": _dungeon}


def generate(
    family: str, split: str = "train", index: int = 0, params: GenParams | None = None
) -> FloorPlan:
    """The plan ``index`` of ``family``'s ``split``: the same arguments, the same walls."""
    if family not in FAMILIES:
        raise FloorPlanError(f"unknown plan family {family!r}; families: {', '.join(FAMILIES)}")
    if split not in SPLITS:
        raise FloorPlanError(f"unknown split {split!r}; splits: {', '.join(SPLITS)}")
    if not isinstance(index, int) or index < 0:
        raise FloorPlanError(f"a plan index is a whole number >= 0, got {index!r}")
    params = params or GenParams()
    name = f"{family}-{split}-{index}"
    for attempt in range(MAX_ATTEMPTS):
        rng = _seed(family, split, index, params, attempt)
        walls, leaves = BUILD[family](rng, params)
        walls += _clutter(leaves, rng, params) if params.clutter > 0 else []
        arr = np.asarray(walls, dtype=np.float64)
        probe = FloorPlan(name, arr, (Start("probe", *_centre(leaves[0]), 0.0),), T, name)
        if check(probe, *AREA[family]) is not None:
            continue
        try:
            start = starts_in(probe, 1, int(rng.integers(2**31)))[0]
        except FloorPlanError:
            continue
        start = Start("start", start.x, start.y, start.yaw)
        meta = {"family": family, "split": split, "index": index, "attempt": attempt,
                "params": asdict(params), "layout_hash": layout_hash(arr)}  # fmt: skip
        plan = FloorPlan(name, arr, (start,), T, name, meta=meta)
        # the same rasters; and, the free space being one region, the same free area
        for key in ("grid", "wall_mask", "clearance", "wall_rectangles", "regions", "free_mask"):
            plan.__dict__[key] = probe.__dict__[key]
        return plan.validate()
    raise FloorPlanError(f"{name}: no valid draw in {MAX_ATTEMPTS} attempts")


def _centre(rect) -> tuple[float, float]:
    x0, y0, x1, y1 = rect
    return (x0 + x1) / 2, (y0 + y1) / 2


def to_yaml_dict(plan: FloorPlan) -> dict:
    """The native YAML structure of ``plan`` (``load_floorplan`` reads it back)."""
    return {
        "name": plan.name,
        "wall_thickness": plan.wall_thickness,
        "walls": [[round(float(v), 4) for v in w] for w in plan.walls],
        "starts": {s.name: [round(s.x, 4), round(s.y, 4), round(s.yaw, 4)] for s in plan.starts},
        **({"meta": plan.meta} if plan.meta else {}),
    }


def contact_sheet(plans: list[FloorPlan], path, columns: int = 10, cell: int = 160):
    """Thumbnails of ``plans`` in a grid, each scaled to fit ``cell`` pixels, as a PNG."""
    from PIL import Image, ImageDraw

    from mapexplore.render import render_plan

    rows = math.ceil(len(plans) / columns)
    sheet = Image.new("RGB", (columns * cell, rows * (cell + 14)), "white")
    draw = ImageDraw.Draw(sheet)
    for k, plan in enumerate(plans):
        xmin, ymin, xmax, ymax = plan.bounds
        scale = (cell - 8) / max(xmax - xmin, ymax - ymin)
        thumb = render_plan(plan, scale=scale, show_starts=True)
        x, y = (k % columns) * cell, (k // columns) * (cell + 14)
        sheet.paste(thumb, (x + 4, y + 4))
        draw.text((x + 4, y + cell - 2), f"{plan.name} {plan.free_area_m2:.0f} m2", fill="black")
    sheet.save(path)
    return path
