"""Floor plans: geometry, built-in plans and importers (``python -m mapexplore.floorplan``)."""

from mapexplore.floorplan.importers import auto_starts, builtin_names, load_floorplan
from mapexplore.floorplan.model import (
    DEFAULT_ROBOT_RADIUS,
    DEFAULT_WALL_THICKNESS,
    FloorPlan,
    FloorPlanError,
    GridSpec,
    Start,
)

__all__ = [
    "DEFAULT_ROBOT_RADIUS",
    "DEFAULT_WALL_THICKNESS",
    "FloorPlan",
    "FloorPlanError",
    "GridSpec",
    "Start",
    "auto_starts",
    "builtin_names",
    "load_floorplan",
]
