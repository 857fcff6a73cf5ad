"""Headless drawing: floor plans, maps, episode frames, GIF and MP4 files (Pillow only).

Everything works on the plan's grid: pixel ``(u, v)`` of a world point ``(x, y)`` is
``((x - x0) * scale, (y_top - y) * scale)``, so maps, walls and trajectories line up.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mapexplore.floorplan.model import FloorPlan
from mapexplore.slam.grid import FREE, OCCUPIED

MAP_COLOURS = {"unknown": (190, 190, 190), "free": (255, 255, 255), "occupied": (20, 20, 20)}
PLAN_FREE, PLAN_WALL = (235, 242, 250), (40, 60, 110)


class _Canvas:
    def __init__(self, plan: FloorPlan, scale: float) -> None:
        g = plan.grid
        self.plan, self.scale = plan, scale
        self.x0, self.y_top = g.origin_x, g.origin_y + g.height * g.resolution
        self.size = (
            max(1, round(g.width * g.resolution * scale)),
            max(1, round(g.height * g.resolution * scale)),
        )

    def px(self, x: float, y: float) -> tuple[float, float]:
        return ((x - self.x0) * self.scale, (self.y_top - y) * self.scale)

    def grid_image(self, rgb: np.ndarray):
        from PIL import Image

        return Image.fromarray(rgb[::-1]).resize(self.size, Image.Resampling.NEAREST)


def map_rgb(ternary: np.ndarray) -> np.ndarray:
    """Colour a ternary map (row 0 = lowest y) as ``(H, W, 3)`` uint8."""
    rgb = np.empty((*ternary.shape, 3), dtype=np.uint8)
    rgb[:] = MAP_COLOURS["unknown"]
    rgb[ternary == FREE] = MAP_COLOURS["free"]
    rgb[ternary == OCCUPIED] = MAP_COLOURS["occupied"]
    return rgb


def render_plan(plan: FloorPlan, scale: float = 60.0, show_starts: bool = True):
    """Draw the plan's free area, walls and named starts; return a PIL image."""
    from PIL import ImageDraw

    cv = _Canvas(plan, scale)
    rgb = np.full((*plan.grid.shape, 3), 255, dtype=np.uint8)
    rgb[plan.free_mask] = PLAN_FREE
    img = cv.grid_image(rgb)
    draw = ImageDraw.Draw(img)
    _draw_walls(draw, cv)
    if show_starts:
        for s in plan.starts:
            _draw_robot(draw, cv, s.as_array(), 0.105, (200, 60, 40))
            u, v = cv.px(s.x, s.y)
            draw.text((u + 6, v - 14), s.name, fill=(120, 20, 10))
    draw.text((4, 2), f"{plan.name}: {plan.free_area_m2:.1f} m2 free", fill=(0, 0, 0))
    return img


def render_frame(
    plan: FloorPlan,
    ternary: np.ndarray,
    pose: np.ndarray,
    scan: np.ndarray | None = None,
    trajectory: Sequence[Sequence[float]] | np.ndarray | None = None,
    *,
    robot_radius: float = 0.105,
    scale: float = 40.0,
    ray_stride: int = 12,
    text: str | None = None,
) -> np.ndarray:
    """One ``rgb_array`` frame: current map, walls, trajectory, rays and robot, ``(H, W, 3)``."""
    from PIL import ImageDraw

    cv = _Canvas(plan, scale)
    img = cv.grid_image(map_rgb(ternary))
    draw = ImageDraw.Draw(img)
    _draw_walls(draw, cv, colour=(90, 120, 200), width=1)
    if scan is not None:
        angles = np.arange(len(scan)) * (2 * np.pi / len(scan)) + pose[2]
        u0, v0 = cv.px(pose[0], pose[1])
        for k in range(0, len(scan), ray_stride):
            x = pose[0] + scan[k] * np.cos(angles[k])
            y = pose[1] + scan[k] * np.sin(angles[k])
            draw.line([(u0, v0), cv.px(x, y)], fill=(250, 160, 150), width=1)
    if trajectory is not None and len(trajectory) > 1:
        draw.line([cv.px(p[0], p[1]) for p in trajectory], fill=(30, 150, 60), width=2)
    _draw_robot(draw, cv, pose, robot_radius, (210, 40, 40))
    if text:
        draw.text((4, 2), text, fill=(0, 0, 0))
    return np.asarray(img)


def _draw_walls(draw, cv: _Canvas, colour=PLAN_WALL, width: int | None = None) -> None:
    for rect in cv.plan.wall_rectangles:
        draw.polygon(
            [cv.px(x, y) for x, y in rect], fill=colour if width is None else None, outline=colour
        )


def _draw_robot(draw, cv: _Canvas, pose: np.ndarray, radius: float, colour) -> None:
    u, v = cv.px(pose[0], pose[1])
    r = max(radius * cv.scale, 2.0)
    draw.ellipse([u - r, v - r, u + r, v + r], outline=colour, width=2)
    hu, hv = cv.px(
        pose[0] + 1.6 * radius * np.cos(pose[2]), pose[1] + 1.6 * radius * np.sin(pose[2])
    )
    draw.line([(u, v), (hu, hv)], fill=colour, width=2)


def save_animation(frames: Sequence[np.ndarray], path: str | Path, fps: float = 10.0) -> Path:
    """Write frames as a GIF (Pillow) or, for ``.mp4``, a video (needs the ``video`` extra)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not frames:
        raise ValueError("no frames to write")
    if path.suffix.lower() == ".gif":
        from PIL import Image

        images = [Image.fromarray(f) for f in frames]
        images[0].save(
            path,
            save_all=True,
            append_images=images[1:],
            duration=max(1, round(1000 / fps)),
            loop=0,
            optimize=False,
        )
        return path
    if path.suffix.lower() == ".mp4":
        try:
            import imageio.v2 as imageio
        except ImportError as exc:  # pragma: no cover - depends on the extra
            raise RuntimeError(
                "writing MP4 needs the 'video' extra: pip install 'mapexplore[video]'"
            ) from exc
        # Even frame sizes for H.264.
        h, w = (frames[0].shape[0] // 2) * 2, (frames[0].shape[1] // 2) * 2
        with imageio.get_writer(path, fps=fps, codec="libx264", macro_block_size=1) as writer:
            for f in frames:
                writer.append_data(f[:h, :w])
        return path
    raise ValueError(f"unknown animation format {path.suffix!r}; use .gif or .mp4")
