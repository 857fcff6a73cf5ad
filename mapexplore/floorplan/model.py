"""Floor plans: wall segments, named start poses and the free area derived from them.

A plan is stored as straight wall segments ``[x0, y0, x1, y1]`` in metres. Each wall is a
solid rectangle of ``wall_thickness`` centred on its segment, with square caps (extended by
half the thickness at both ends) so that walls meeting at a corner close it. The same
rectangles are used by the physics (pymunk polygons) and by the lidar (their edges), so the
two agree exactly.

The free area is never typed in: the plan is rasterised on a :class:`GridSpec` and flood-filled
from the start poses; free space that reaches the border of the raster has leaked out of the
drawing and is rejected.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path

import numpy as np
from scipy import ndimage

from mapexplore.errors import FloorPlanError

#: Default wall thickness in metres.
DEFAULT_WALL_THICKNESS = 0.05
#: Default robot radius used to validate start poses (TurtleBot3 Burger).
DEFAULT_ROBOT_RADIUS = 0.105
#: Margin of raster around the walls' bounding box, in metres.
GRID_MARGIN = 0.5


@dataclass(frozen=True, slots=True)
class GridSpec:
    """A regular grid over the plane.

    Cell ``(row, col)`` covers ``[x0 + col*res, x0 + (col+1)*res) x [y0 + row*res, ...)``;
    row 0 is the lowest ``y`` (the map is stored bottom-up, as ROS stores its origin).
    """

    origin_x: float
    origin_y: float
    width: int
    height: int
    resolution: float

    @property
    def shape(self) -> tuple[int, int]:
        return (self.height, self.width)

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(xs, ys)``: the x coordinate of each column and y of each row."""
        xs = self.origin_x + (np.arange(self.width) + 0.5) * self.resolution
        ys = self.origin_y + (np.arange(self.height) + 0.5) * self.resolution
        return xs, ys

    def world_to_cell(self, x: float, y: float) -> tuple[int, int]:
        """Return ``(row, col)`` of the cell containing ``(x, y)``."""
        return (
            math.floor((y - self.origin_y) / self.resolution),
            math.floor((x - self.origin_x) / self.resolution),
        )

    def contains_cell(self, row: int, col: int) -> bool:
        return 0 <= row < self.height and 0 <= col < self.width


@dataclass(frozen=True, slots=True)
class Start:
    """A named start pose ``(x, y, yaw)`` in metres and radians."""

    name: str
    x: float
    y: float
    yaw: float

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.yaw], dtype=np.float64)


@dataclass(frozen=True)
class FloorPlan:
    """An indoor floor plan.

    Args:
        name: Short name of the plan.
        walls: Array ``(K, 4)`` of wall segments ``[x0, y0, x1, y1]`` in metres.
        starts: Named start poses.
        wall_thickness: Thickness of every wall in metres.
        source: File the plan was read from, used in error messages.
        resolution: Cell size of the raster used for the free area (and the maps).
    """

    name: str
    walls: np.ndarray
    starts: tuple[Start, ...]
    wall_thickness: float = DEFAULT_WALL_THICKNESS
    source: str = "<memory>"
    resolution: float = 0.05
    meta: dict = field(default_factory=dict, compare=False)

    # ----------------------------------------------------------------- geometry
    @cached_property
    def wall_rectangles(self) -> np.ndarray:
        """Corners of each wall rectangle, ``(K, 4, 2)``, counter-clockwise."""
        return wall_rectangles(self.walls, self.wall_thickness)

    @cached_property
    def wall_edges(self) -> np.ndarray:
        """All rectangle edges ``(4K, 4)`` as ``[x0, y0, x1, y1]``, counter-clockwise."""
        rect = self.wall_rectangles
        nxt = np.roll(rect, -1, axis=1)
        return np.concatenate([rect, nxt], axis=2).reshape(-1, 4)

    @cached_property
    def bounds(self) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` of the walls, thickness included."""
        pts = self.wall_rectangles.reshape(-1, 2)
        return (
            float(pts[:, 0].min()),
            float(pts[:, 1].min()),
            float(pts[:, 0].max()),
            float(pts[:, 1].max()),
        )

    @cached_property
    def grid(self) -> GridSpec:
        """The raster on which the free area and every map of this plan live."""
        return grid_over(self.bounds, self.resolution)

    @cached_property
    def wall_mask(self) -> np.ndarray:
        """Boolean raster, True where a wall covers the cell centre (thickened to one cell)."""
        return rasterise_walls(self.walls, self.wall_thickness, self.grid)

    @cached_property
    def free_mask(self) -> np.ndarray:
        """Boolean raster of the free space reachable from the starts (4-connected)."""
        return self._flood_free()

    @property
    def free_area_m2(self) -> float:
        return float(self.free_mask.sum()) * self.resolution**2

    def start(self, name: str) -> Start:
        for s in self.starts:
            if s.name == name:
                return s
        names = ", ".join(s.name for s in self.starts)
        raise FloorPlanError(f"{self.source}: no start named {name!r}; starts are: {names}")

    @cached_property
    def clearance(self) -> np.ndarray:
        """Distance in metres from each free cell centre to the nearest wall cell."""
        return ndimage.distance_transform_edt(~self.wall_mask) * self.resolution

    def in_frame(self, frame: GridSpec) -> FloorPlan:
        """This plan on the larger raster ``frame`` (same lattice and resolution): the same
        walls and starts, its masks padded. Plans of one many-plan source share a frame."""
        own = self.grid
        col = round((own.origin_x - frame.origin_x) / self.resolution)
        row = round((own.origin_y - frame.origin_y) / self.resolution)
        if (
            abs(frame.resolution - self.resolution) > 1e-12
            or abs(frame.origin_x + col * self.resolution - own.origin_x) > 1e-6
            or abs(frame.origin_y + row * self.resolution - own.origin_y) > 1e-6
            or not (0 <= col and col + own.width <= frame.width)
            or not (0 <= row and row + own.height <= frame.height)
        ):
            raise FloorPlanError(f"{self.source}: the plan does not fit the source's frame {frame}")
        if own == frame:
            return self
        out = replace(self)
        for key in ("wall_mask", "free_mask"):  # clearance follows from wall_mask if asked
            padded = np.zeros(frame.shape, dtype=bool)
            padded[row : row + own.height, col : col + own.width] = getattr(self, key)
            out.__dict__[key] = padded
        out.__dict__["grid"] = frame
        out.__dict__["wall_rectangles"] = self.wall_rectangles
        return out

    # -------------------------------------------------------------- validation
    def validate(self, robot_radius: float = DEFAULT_ROBOT_RADIUS) -> FloorPlan:
        """Check the plan and return it; raise :class:`FloorPlanError` naming the problem."""
        src = self.source
        if self.walls.ndim != 2 or self.walls.shape[1] != 4 or len(self.walls) == 0:
            raise FloorPlanError(f"{src}: 'walls' must be a non-empty list of [x0, y0, x1, y1]")
        if not np.all(np.isfinite(self.walls)):
            raise FloorPlanError(f"{src}: 'walls' contains a non-finite number")
        if self.wall_thickness <= 0:
            raise FloorPlanError(f"{src}: 'wall_thickness' must be positive")
        if not self.starts:
            raise FloorPlanError(f"{src}: the plan has no starts")
        xmin, ymin, xmax, ymax = self.bounds
        for s in self.starts:
            if not (xmin < s.x < xmax and ymin < s.y < ymax):
                raise FloorPlanError(
                    f"{src}: start {s.name!r} at ({s.x:g}, {s.y:g}) is outside the plan "
                    f"(walls span x {xmin:g}..{xmax:g}, y {ymin:g}..{ymax:g})"
                )
            d = distance_to_walls(np.array([[s.x, s.y]]), self.wall_rectangles)[0]
            if d < robot_radius:
                where = "inside a wall" if d <= 0 else f"{d:.3f} m from a wall"
                raise FloorPlanError(
                    f"{src}: start {s.name!r} at ({s.x:g}, {s.y:g}) is {where}; it must be "
                    f"at least the robot radius ({robot_radius:g} m) away"
                )
        _ = self.free_mask  # raises on leaks and empty space
        return self

    @cached_property
    def regions(self) -> tuple[np.ndarray, int, np.ndarray]:
        """The open space's 4-connected regions: ``(labels, count, border labels)``; a
        region with a border label leaks out of the drawing."""
        labels, count = ndimage.label(~self.wall_mask)
        border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
        return labels, count, border

    def _flood_free(self) -> np.ndarray:
        src = self.source
        labels, _, border = self.regions
        keep = set()
        for s in self.starts:
            row, col = self.grid.world_to_cell(s.x, s.y)
            lab = labels[row, col] if self.grid.contains_cell(row, col) else 0
            if lab == 0:
                raise FloorPlanError(f"{src}: start {s.name!r} lies on a wall cell")
            if lab in border:
                raise FloorPlanError(
                    f"{src}: free space around start {s.name!r} leaks out of the drawing; "
                    "the outer wall is open"
                )
            keep.add(int(lab))
        mask = np.isin(labels, sorted(keep))
        if not mask.any():
            raise FloorPlanError(f"{src}: the plan has zero free area")
        return mask


def grid_over(bounds: tuple[float, float, float, float], res: float) -> GridSpec:
    """The raster over ``bounds`` (walls included) plus :data:`GRID_MARGIN`. Cell centres lie
    on multiples of the resolution, so a wall drawn on a round coordinate covers one row of
    centres rather than straddling two, and every such raster shares one lattice."""
    xmin, ymin, xmax, ymax = bounds
    x0 = (math.floor((xmin - GRID_MARGIN) / res) - 0.5) * res
    y0 = (math.floor((ymin - GRID_MARGIN) / res) - 0.5) * res
    width = math.ceil((xmax + GRID_MARGIN - x0) / res)
    height = math.ceil((ymax + GRID_MARGIN - y0) / res)
    return GridSpec(x0, y0, width, height, res)


def wall_rectangles(walls: np.ndarray, thickness: float) -> np.ndarray:
    """Return the counter-clockwise corners ``(K, 4, 2)`` of square-capped wall rectangles."""
    p0, p1 = walls[:, :2], walls[:, 2:]
    d = p1 - p0
    length = np.linalg.norm(d, axis=1, keepdims=True)
    u = np.where(length > 0, d / np.maximum(length, 1e-12), np.array([[1.0, 0.0]]))
    n = np.stack([-u[:, 1], u[:, 0]], axis=1)
    h = thickness / 2
    a, b = p0 - u * h, p1 + u * h
    return np.stack([a - n * h, b - n * h, b + n * h, a + n * h], axis=1)


def distance_to_walls(points: np.ndarray, rects: np.ndarray) -> np.ndarray:
    """Signed-free distance from each point ``(P, 2)`` to the union of rectangles.

    Returns 0 for points inside a rectangle, else the Euclidean distance to the nearest one.
    """
    a, b, d = rects[:, 0], rects[:, 1], rects[:, 3]
    ex, ey = b - a, d - a
    lx, ly = np.linalg.norm(ex, axis=1), np.linalg.norm(ey, axis=1)
    ux, uy = ex / lx[:, None], ey / ly[:, None]
    rel = points[:, None, :] - a[None]
    s = np.einsum("pkc,kc->pk", rel, ux)
    t = np.einsum("pkc,kc->pk", rel, uy)
    ds = np.maximum(np.maximum(-s, s - lx[None]), 0)
    dt = np.maximum(np.maximum(-t, t - ly[None]), 0)
    return np.hypot(ds, dt).min(axis=1)


def rasterise_walls(walls: np.ndarray, thickness: float, grid: GridSpec) -> np.ndarray:
    """Mark cells whose centre lies in a wall rectangle thickened to at least one cell.

    The rectangle is taken half-open (``-h <= d < h`` across and along), so a wall of
    thickness ``k`` cells covers ``k`` rows of centres and areas stay unbiased. A band at
    least one cell wide cannot be crossed by a 4-connected step, so a closed drawing never
    leaks through a thin wall because of the raster.
    """
    mask = np.zeros(grid.shape, dtype=bool)
    xs, ys = grid.cell_centres()
    half = max(thickness, grid.resolution) / 2
    eps = 1e-7 * grid.resolution  # keeps ties on the same side despite rounding
    for x0, y0, x1, y1 in walls:
        if (x1, y1) < (x0, y0):  # one orientation per direction: ties fall the same way
            x0, y0, x1, y1 = x1, y1, x0, y0
        length = math.hypot(x1 - x0, y1 - y0)
        ux, uy = ((x1 - x0) / length, (y1 - y0) / length) if length > 0 else (1.0, 0.0)
        pad = half + grid.resolution  # the exact test below decides; this only bounds it
        lo_x, hi_x = min(x0, x1) - pad, max(x0, x1) + pad
        lo_y, hi_y = min(y0, y1) - pad, max(y0, y1) + pad
        c0, c1 = np.searchsorted(xs, lo_x), np.searchsorted(xs, hi_x, side="right")
        r0, r1 = np.searchsorted(ys, lo_y), np.searchsorted(ys, hi_y, side="right")
        if c0 >= c1 or r0 >= r1:
            continue
        gx, gy = np.meshgrid(xs[c0:c1] - x0, ys[r0:r1] - y0)
        along = gx * ux + gy * uy
        across = -gx * uy + gy * ux
        inside = (
            (along >= -half - eps)
            & (along < length + half - eps)
            & (across >= -half - eps)
            & (across < half - eps)
        )
        mask[r0:r1, c0:c1] |= inside
    return mask


def parse_plan_dict(data: object, source: str, resolution: float = 0.05) -> FloorPlan:
    """Build a :class:`FloorPlan` from the native YAML structure, with clear errors."""
    if not isinstance(data, dict):
        raise FloorPlanError(f"{source}: expected a mapping with keys 'name', 'walls', 'starts'")
    missing = [k for k in ("walls", "starts") if k not in data]
    if missing:
        raise FloorPlanError(f"{source}: missing key(s) {', '.join(map(repr, missing))}")
    name = str(data.get("name", Path(source).stem))
    try:
        walls = np.asarray(data["walls"], dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise FloorPlanError(f"{source}: 'walls' must be a list of [x0, y0, x1, y1]") from exc
    if walls.ndim != 2 or walls.shape[1] != 4:
        raise FloorPlanError(f"{source}: 'walls' must be a list of [x0, y0, x1, y1]")
    starts = parse_starts(data["starts"], source)
    thickness = data.get("wall_thickness", DEFAULT_WALL_THICKNESS)
    if not isinstance(thickness, int | float) or thickness <= 0:
        raise FloorPlanError(f"{source}: 'wall_thickness' must be a positive number")
    return FloorPlan(name, walls, starts, float(thickness), source, resolution)


def parse_starts(raw: object, source: str) -> tuple[Start, ...]:
    """Parse ``{name: [x, y, yaw]}`` into start poses."""
    if not isinstance(raw, dict) or not raw:
        raise FloorPlanError(f"{source}: 'starts' must be a mapping name: [x, y, yaw]")
    out = []
    for key, pose in raw.items():
        if (
            not isinstance(pose, list | tuple)
            or len(pose) != 3
            or not all(isinstance(v, int | float) for v in pose)
        ):
            raise FloorPlanError(f"{source}: start {key!r} must be [x, y, yaw] in metres/radians")
        if not all(math.isfinite(v) for v in pose):
            raise FloorPlanError(f"{source}: start {key!r} must be finite numbers, got {pose}")
        out.append(Start(str(key), float(pose[0]), float(pose[1]), float(pose[2])))
    return tuple(out)
