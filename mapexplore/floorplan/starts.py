"""Start poses picked from a plan's free space, from a seed (imported plans without a
starts sidecar, and generated plans)."""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from mapexplore.errors import FloorPlanError
from mapexplore.floorplan.model import DEFAULT_ROBOT_RADIUS, FloorPlan, Start

#: Extra clearance beyond the robot radius for automatically picked starts, in metres.
AUTO_START_MARGIN = 0.15


def auto_starts(
    walls: np.ndarray,
    thickness: float,
    n: int,
    seed: int,
    radius: float = DEFAULT_ROBOT_RADIUS,
    resolution: float = 0.05,
    source: str = "<memory>",
) -> tuple[Start, ...]:
    """Pick ``n`` well-spread free poses in the largest enclosed region, from the seed
    (:func:`starts_in` of the plan the walls draw)."""
    probe = FloorPlan("probe", walls, (), thickness, source, resolution)
    return starts_in(probe, n, seed, radius)


def starts_in(plan: FloorPlan, n: int, seed: int, radius: float = DEFAULT_ROBOT_RADIUS):
    """``n`` well-spread free poses in ``plan``'s largest enclosed region, from the seed.

    The first pose is drawn uniformly among cells with enough clearance; each next one is the
    candidate farthest from those already chosen (ties broken by the seeded draw order).
    Only the plan's walls and raster are read (not its starts).
    """
    source, resolution, grid = plan.source, plan.resolution, plan.grid
    labels, count, border = plan.regions
    border = set(border.tolist())
    sizes = ndimage.sum_labels(np.ones_like(labels), labels, index=np.arange(1, count + 1))
    inner = [(size, lab) for lab, size in enumerate(sizes, start=1) if lab not in border]
    if not inner:
        raise FloorPlanError(f"{source}: no enclosed free space; the outer wall is open")
    region = labels == max(inner)[1]
    ok = region & (plan.clearance >= radius + AUTO_START_MARGIN + resolution)
    rows, cols = np.nonzero(ok)
    if len(rows) == 0:
        raise FloorPlanError(f"{source}: no free pose with enough clearance for the robot")
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(rows))
    xs, ys = grid.cell_centres()
    pts = np.stack([xs[cols[order]], ys[rows[order]]], axis=1)
    chosen = [0]
    dist = np.hypot(*(pts - pts[0]).T)
    while len(chosen) < min(n, len(pts)):
        nxt = int(np.argmax(dist))
        chosen.append(nxt)
        dist = np.minimum(dist, np.hypot(*(pts - pts[nxt]).T))
    yaws = rng.uniform(-math.pi, math.pi, size=len(chosen))
    return tuple(
        Start(f"auto{i}", float(pts[j, 0]), float(pts[j, 1]), float(yaw))
        for i, (j, yaw) in enumerate(zip(chosen, yaws, strict=True))
    )
