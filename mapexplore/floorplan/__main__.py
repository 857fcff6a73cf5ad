"""Inspect floor plans from the command line.

python -m mapexplore.floorplan info NAME_OR_PATH [--json]
python -m mapexplore.floorplan render NAME_OR_PATH out.png
python -m mapexplore.floorplan list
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
    args = parser.parse_args(argv)

    if args.command == "list":
        print("\n".join(builtin_names()))
        return 0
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


if __name__ == "__main__":
    sys.exit(main())
