"""``mrcussp demo``: LCBS on the bundled room-32-32-4 instance with two objectives."""

from __future__ import annotations

import argparse
from importlib import resources

import numpy as np

from planner import CostModel, MapfProblem, Objective, lcbs, validate_plan
from planner.movingai import parse_map, parse_scen


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the bundled demo end to end")
    p.add_argument("--robots", type=int, default=12)
    p.add_argument("-t", "--time-limit", type=float, default=60.0)
    p.set_defaults(func=run)


def bundled_problem(robots: int) -> MapfProblem:
    base = resources.files("planner") / "data" / "movingai"
    grid = parse_map((base / "room-32-32-4.map").read_text(), name="room-32-32-4")
    rows = parse_scen((base / "room-32-32-4-even-1.scen").read_text())
    # second objective: "exposure", 1 on the cells of the map's corridor cross (rows and
    # columns 15-16), 0 elsewhere: robots that put it first avoid the central crossing
    exposure = np.zeros((grid.height, grid.width))
    exposure[15:17, :] = 1
    exposure[:, 15:17] = 1
    objs = (Objective("exposure", exposure), Objective("time", np.ones_like(exposure)))
    return MapfProblem(
        grid,
        CostModel(grid, objs),
        [r.start for r in rows[:robots]],
        [r.goal for r in rows[:robots]],
    )


def run(args: argparse.Namespace) -> int:
    problem = bundled_problem(args.robots)
    names = problem.costs.names
    print(f"demo: {problem.num_agents} robots on room-32-32-4, objectives {', '.join(names)}")
    code = 0
    for order in ((0, 1), (1, 0)):
        res = lcbs(problem, order, time_limit=args.time_limit)
        label = " > ".join(names[i] for i in order)
        print(
            f"\norder {label}: {res.status.value} in {res.stats.seconds:.2f} s "
            f"({res.stats.ct_expanded} CT nodes)"
        )
        if not res.solved:
            code = 1
            continue
        bad = validate_plan(problem, res.paths, res.costs)
        print("validator: " + ("ok" if not bad else bad[0].message))
        print("total: " + ", ".join(f"{n}={v}" for n, v in zip(names, res.total, strict=True)))
        for i, (p, c) in enumerate(zip(res.paths, res.costs, strict=True)):
            print(f"  robot {i:2d} {p[0]} -> {p[-1]}: {len(p) - 1:3d} steps, cost {list(c)}")
        code = code or (1 if bad else 0)
    return code
