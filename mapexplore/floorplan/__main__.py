"""Inspect floor plans from the command line.

python -m mapexplore.floorplan info NAME_OR_PATH [--json]
python -m mapexplore.floorplan render NAME_OR_PATH out.png
python -m mapexplore.floorplan list
python -m mapexplore.floorplan generate FAMILY --split test --index 17 --out plan.yaml
python -m mapexplore.floorplan generate FAMILY --split test --count 100 --out DIR [--ros]

NAME_OR_PATH may be a generated plan: gen:FAMILY/SPLIT/INDEX (e.g. gen:rooms/test/17).
"""

from __future__ import annotations

import argparse
import json
import sys

from mapexplore.floorplan.importers import builtin_names, load_floorplan
from mapexplore.floorplan.model import FloorPlan, FloorPlanError


def describe(plan: FloorPlan) -> dict:
    """The plan's summary as printed by ``info --json``."""
    xmin, ymin, xmax, ymax = plan.bounds
    return {
        "name": plan.name,
        "source": plan.source,
        "free_area_m2": round(plan.free_area_m2, 3),
        "bounds": [round(v, 4) for v in (xmin, ymin, xmax, ymax)],
        "wall_count": len(plan.walls),
        "starts": {s.name: [round(s.x, 4), round(s.y, 4), round(s.yaw, 4)] for s in plan.starts},
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m mapexplore.floorplan",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True)
    info = sub.add_parser("info", help="print name, free area, bounds and starts")
    info.add_argument("plan", help="built-in name or path (.yaml native/ROS, .json HouseExpo)")
    info.add_argument("--json", action="store_true", help="print JSON")
    info.add_argument("--seed", type=int, default=0, help="seed for auto-picked starts")
    render = sub.add_parser("render", help="draw the plan with its free area and starts")
    render.add_argument("plan")
    render.add_argument("out", help="output PNG path")
    render.add_argument("--seed", type=int, default=0)
    render.add_argument("--scale", type=float, default=60.0, help="pixels per metre")
    sub.add_parser("list", help="list the built-in plans")
    gen = sub.add_parser("generate", help="write generated plans as native YAML (and ROS maps)")
    gen.add_argument("family", help="rooms or dungeon")
    gen.add_argument("--split", default="train", help="train, val or test")
    gen.add_argument("--index", type=int, default=0, help="the first plan's index")
    gen.add_argument("--count", type=int, default=None, help="plans INDEX.. into the DIR --out")
    gen.add_argument("--clutter", type=float, default=0.0, help="furniture, 0 to 1")
    gen.add_argument("--ros", action="store_true", help="also write ROS map_server maps")
    gen.add_argument("--out", required=True, help="a .yaml file, or a directory with --count")
    args = parser.parse_args(argv)

    if args.command == "list":
        print("\n".join(builtin_names()))
        return 0
    if args.command == "generate":
        return _generate(args)
    try:
        plan = load_floorplan(args.plan, seed=args.seed)
    except FloorPlanError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.command == "info":
        d = describe(plan)
        if args.json:
            print(json.dumps(d))
        else:
            b = d["bounds"]
            print(f"name:       {d['name']}")
            print(f"source:     {d['source']}")
            print(f"free area:  {d['free_area_m2']:.2f} m²")
            print(f"bounds:     x {b[0]:g}..{b[2]:g} m, y {b[1]:g}..{b[3]:g} m")
            print(f"walls:      {d['wall_count']}")
            for name, (x, y, yaw) in d["starts"].items():
                print(f"start:      {name:<12} x={x:g} y={y:g} yaw={yaw:g}")
        return 0
    from mapexplore.render import render_plan

    render_plan(plan, scale=args.scale).save(args.out)
    print(args.out)
    return 0


def _generate(args) -> int:
    """``generate``: one plan into a YAML file, or ``--count`` plans and a contact sheet."""
    from pathlib import Path

    import yaml

    from mapexplore.floorplan.generate import GenParams, contact_sheet, generate, to_yaml_dict

    params = GenParams(clutter=args.clutter)
    count = 1 if args.count is None else args.count
    try:
        plans = [generate(args.family, args.split, args.index + k, params) for k in range(count)]
    except FloorPlanError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    paths = [out] if args.count is None else [out / f"{p.name}.yaml" for p in plans]
    out.parent.mkdir(parents=True, exist_ok=True) if args.count is None else out.mkdir(
        parents=True, exist_ok=True
    )
    for plan, path in zip(plans, paths, strict=True):
        path.write_text(yaml.safe_dump(to_yaml_dict(plan), sort_keys=False))
        if args.ros:
            _write_ros(plan, path.parent / "ros" / path.stem)
    if args.count is not None:
        contact_sheet(plans, out / "contact_sheet.png")
    print(out)
    return 0


def _write_ros(plan: FloorPlan, stem) -> None:
    """The plan as a ROS map_server map in ``ros/`` beside its YAML (``.pgm`` + ``.yaml``:
    free, walls, unknown outside) with its starts in the ``.starts.yaml`` sidecar that the
    importer reads."""
    import numpy as np
    import yaml

    from mapexplore.slam.grid import FREE, OCCUPIED, UNKNOWN, save_ros_map

    ternary = np.full(plan.grid.shape, UNKNOWN, dtype=np.int8)
    ternary[plan.free_mask] = FREE
    ternary[plan.wall_mask] = OCCUPIED
    save_ros_map(ternary, plan.grid, stem)
    starts = {s.name: [round(s.x, 4), round(s.y, 4), round(s.yaw, 4)] for s in plan.starts}
    stem.with_suffix(".starts.yaml").write_text(yaml.safe_dump({"starts": starts}))


if __name__ == "__main__":
    sys.exit(main())
