"""Plan sources: where the robots of an env get their floor plans.

``env.floorplan`` names one of

* one plan: a built-in name, a file, or ``gen:FAMILY/SPLIT/INDEX``: every robot, every episode;
* many plans: a list (``env.floorplan=[maze,apartment]``), a directory of plan files, a glob
  (``'plans/*.yaml'``), or ``gen:FAMILY/SPLIT``: each robot draws its own plan at each of its
  resets, from the env's seeded generator (a list, directory or glob uniformly; the generator
  a fresh index of the split).

The plans of a many-plan source share one raster, its **frame**: a grid over the union of
their bounds, so that every robot's map has the same shape and the same cell for the same
point. A plan keeps its own coordinates; only its raster grows (:meth:`FloorPlan.in_frame`).
"""

from __future__ import annotations

import glob as globbing
from pathlib import Path

import numpy as np

from mapexplore.floorplan.model import (
    DEFAULT_ROBOT_RADIUS,
    DEFAULT_WALL_THICKNESS,
    FloorPlan,
    FloorPlanError,
    GridSpec,
    grid_over,
)

#: File suffixes a directory or glob source reads (``*.starts.yaml`` sidecars are skipped).
PLAN_SUFFIXES = (".yaml", ".yml", ".json")


def union_bounds(plans: list[FloorPlan]) -> tuple[float, float, float, float]:
    b = np.array([p.bounds for p in plans])
    return (float(b[:, 0].min()), float(b[:, 1].min()), float(b[:, 2].max()), float(b[:, 3].max()))


class PlanSource:
    """Plans for the robots of one env.

    Attributes:
        name: What ``env.floorplan`` said, for run records.
        varies: ``False`` when every robot has the same plan for good.
        finite: ``True`` when the source draws from a fixed set of plans (not the generator).
        bounds: Union of every plan's wall bounds (the pose feature scales by it).
        frame: The raster every plan of the source lives on.
    """

    name: str
    varies: bool
    finite: bool = True
    bounds: tuple[float, float, float, float]
    frame: GridSpec

    def draw(self, rng: np.random.Generator) -> tuple[int, FloorPlan]:
        """A plan (on the source's frame) for a robot's next episode, with its id."""
        raise NotImplementedError

    def describe(self, plan_id: int) -> tuple[str, list[str]]:
        """The name and start names of plan ``plan_id`` (what an episode row records)."""
        raise NotImplementedError


def _names(plan: FloorPlan) -> tuple[str, list[str]]:
    return plan.name, [s.name for s in plan.starts]


class OnePlan(PlanSource):
    """The same plan for every robot and episode."""

    varies = False

    def __init__(self, plan: FloorPlan) -> None:
        self.plan, self.name = plan, plan.name
        self.bounds, self.frame = plan.bounds, plan.grid

    def draw(self, rng: np.random.Generator) -> tuple[int, FloorPlan]:
        return 0, self.plan

    def describe(self, plan_id: int) -> tuple[str, list[str]]:
        return _names(self.plan)


class PlanList(PlanSource):
    """A fixed set of plans, drawn uniformly at each reset."""

    varies = True

    def __init__(self, plans: list[FloorPlan], name: str) -> None:
        if not plans:
            raise FloorPlanError(f"{name}: the plan source holds no plans")
        res = {p.resolution for p in plans}
        if len(res) > 1:
            raise FloorPlanError(f"{name}: plans of one source need one resolution, got {res}")
        self.name = name
        self.bounds = union_bounds(plans)
        self.frame = grid_over(self.bounds, plans[0].resolution)
        self.plans = [p.in_frame(self.frame) for p in plans]

    def draw(self, rng: np.random.Generator) -> tuple[int, FloorPlan]:
        i = int(rng.integers(len(self.plans)))
        return i, self.plans[i]

    def describe(self, plan_id: int) -> tuple[str, list[str]]:
        return _names(self.plans[plan_id])


class GeneratedPlans(PlanSource):
    """A fresh plan of a generated family's split at every reset (``gen:FAMILY/SPLIT``)."""

    varies = True
    finite = False
    #: Draws index plans 0 .. INDICES - 1 of the split.
    INDICES = 2**31

    def __init__(self, family: str, split: str) -> None:
        from mapexplore.floorplan import generate as G

        if family not in G.FAMILIES:
            raise FloorPlanError(
                f"unknown plan family {family!r}; families: {', '.join(G.FAMILIES)}"
            )
        if split not in G.SPLITS:
            raise FloorPlanError(f"unknown split {split!r}; splits: {', '.join(G.SPLITS)}")
        self.family, self.split = family, split
        self.name = f"gen:{family}/{split}"
        half = DEFAULT_WALL_THICKNESS / 2
        w, h = G.EXTENT[family]
        self.bounds = (-half, -half, w + half, h + half)
        self.frame = grid_over(self.bounds, 0.05)

    def draw(self, rng: np.random.Generator) -> tuple[int, FloorPlan]:
        from mapexplore.floorplan.generate import generate

        i = int(rng.integers(self.INDICES))
        return i, generate(self.family, self.split, i).in_frame(self.frame)

    def describe(self, plan_id: int) -> tuple[str, list[str]]:
        return f"{self.family}-{self.split}-{plan_id}", ["start"]


def plan_files(spec: str) -> list[Path] | None:
    """The plan files a directory or glob names (sorted), or ``None`` if ``spec`` is neither."""
    path = Path(spec).expanduser()
    if path.is_dir():
        files = [p for p in path.iterdir() if p.is_file()]
    elif any(ch in spec for ch in "*?["):
        files = [Path(p) for p in globbing.glob(str(path)) if Path(p).is_file()]
    else:
        return None
    return sorted(
        p
        for p in files
        if p.suffix.lower() in PLAN_SUFFIXES and not p.name.endswith(".starts.yaml")
    )


def open_source(
    spec: object, *, seed: int = 0, robot_radius: float = DEFAULT_ROBOT_RADIUS
) -> PlanSource:
    """The :class:`PlanSource` that ``env.floorplan`` (a string or a list) names.

    Raises:
        FloorPlanError: for a plan that cannot be read, an empty directory or glob, or a bad
            ``gen:`` key.
    """
    from mapexplore.floorplan.importers import load_floorplan

    if isinstance(spec, FloorPlan):
        return OnePlan(spec)
    if isinstance(spec, PlanSource):
        return spec
    load = lambda s: load_floorplan(s, seed=seed, robot_radius=robot_radius)  # noqa: E731
    if not isinstance(spec, str):  # a list (Hydra's ListConfig included)
        names = [str(s) for s in spec]
        if len(names) == 1:
            return OnePlan(load(names[0]))
        return PlanList([load(s) for s in names], "[" + ",".join(names) + "]")
    if spec.startswith("gen:") and spec.count("/") == 1:
        family, split = spec.removeprefix("gen:").split("/")
        return GeneratedPlans(family, split)
    files = None if spec.startswith("gen:") else plan_files(spec)
    if files is None:
        return OnePlan(load(spec))
    if not files:
        raise FloorPlanError(f"{spec}: no plan files ({', '.join(PLAN_SUFFIXES)}) there")
    return PlanList([load(str(f)) for f in files], spec)
