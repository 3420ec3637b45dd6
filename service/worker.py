"""Functions that run inside the solver processes (``spawn``): they get picklable
arguments and return plain data. Nothing here touches the event loop."""

from __future__ import annotations

import os
import signal
import time
from typing import Any

from schemas.mapping import result_json, to_problem
from schemas.problem import ProblemSpec


def init() -> None:
    """Worker start-up: leave Ctrl-C to the parent, which shuts the pool down in order."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def ping() -> int:
    """Warm-up: importing this module already loaded numpy and the planner."""
    return os.getpid()


def sleep(seconds: float) -> float:
    """A job that ignores every budget: used to exercise worker reclamation."""
    time.sleep(seconds)
    return seconds


def solve(
    spec: ProblemSpec,
    algorithm: str,
    order: tuple[int, ...] | None,
    time_limit: float,
    max_expansions: int | None,
    horizon: int | None,
) -> dict[str, Any]:
    """Run one planner; the result is ``mrcussp plan --json``'s object."""
    from planner import cbs, lcbs, validate_plan
    from planner.lcbs import LcbsConfig

    problem = to_problem(spec)
    config = LcbsConfig(horizon=horizon)
    if algorithm == "lcbs":
        res = lcbs(
            problem, order, time_limit=time_limit, max_expansions=max_expansions, config=config
        )
    elif algorithm == "cbs":
        res = cbs(problem, time_limit=time_limit, max_expansions=max_expansions, config=config)
    else:  # the service only dispatches available algorithms
        raise ValueError(f"algorithm {algorithm!r} is not available")
    if res.solved:
        # cbs optimises the first objective alone: its cost vectors are not the problem's
        claimed = res.costs if algorithm == "lcbs" else None
        bad = validate_plan(problem, res.paths, claimed)
        if bad:  # never expected: planner and validator are independent
            raise RuntimeError(f"plan failed validation: {bad[0].message}")
    return result_json(res)


def validate(
    spec: ProblemSpec,
    paths: list[list[tuple[int, int]]],
    costs: list[list[float]] | None,
) -> list[dict[str, Any]]:
    from planner import validate_plan

    problem = to_problem(spec)
    return [
        {"kind": v.kind, "message": v.message, "robots": list(v.robots), "time": v.time}
        for v in validate_plan(problem, paths, costs)
    ]
