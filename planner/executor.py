"""Simulated execution of both stages: observations, slip, deviation detection, replanning.

The pieces live by concept: :mod:`planner.world` (the budgets :class:`Limits`, the motion
model :func:`slip_step`, staffed landmarks, stage 1's joint moves), :mod:`planner.inference`
(stage 1: :func:`run_inference` and the policy protocol) and this module (stage 2:
:func:`navigate`, the executed costs). Every public name of the three is importable from
here, as before the split.

Paper notation -> code
----------------------
* World state, observations, motion model ``T``: see :mod:`planner.world` and
  :mod:`planner.inference`.
* Planning uses the most-likely-outcome determinisation (the plans assume every move
  succeeds); the executor compares each realised step with the plan and replans the
  current stage from where the robots stand as soon as they differ.
* Stage 2 is LCBS from where the robots stand to their goals under the inferred
  context's order (:func:`navigate`).

Guarantee
---------
Every run ends: each search has a deadline and an expansion budget, stage 1 stops after
``max_rounds`` planning rounds or ``max_steps`` time steps, and stage 2 after
``max_replans`` replans; hitting any limit is reported as a status, never a hang. The
simulation is deterministic given the seed. The executed trajectories are collision-free
(every joint step of a plan is, and :func:`slip_step` preserves it).
"""

from __future__ import annotations

import random
import time
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum

from planner.algorithms import Stage2Choice, parse_stage2, solve_stage2
from planner.costs import Number
from planner.domain import Domain
from planner.errors import InvalidProblem
from planner.grid import XY
from planner.inference import (
    InferenceResult,
    InferenceState,
    InferenceStatus,
    Observation,
    Stage1Policy,
    Targets,
    run_inference,
)
from planner.problem import MapfProblem
from planner.result import PlanResult, Status
from planner.validate import recompute_quantised
from planner.world import (
    Limits,
    default_search_config,
    observations_at,
    pad_paths,
    plan_moves,
    slip_step,
)

__all__ = [
    "InferenceResult",
    "InferenceState",
    "InferenceStatus",
    "Limits",
    "NavigationResult",
    "Observation",
    "RunStatus",
    "Stage1Policy",
    "Targets",
    "default_search_config",
    "executed_cost",
    "navigate",
    "observations_at",
    "plan_moves",
    "run_inference",
    "slip_step",
]


class RunStatus(str, Enum):
    SOLVED = "solved"  #: belief collapsed and every robot reached its goal
    UNDETERMINED = "undetermined"  #: goals reached, but under the most likely context only
    TIMEOUT = "timeout"
    INFEASIBLE = "infeasible"


@dataclass(frozen=True)
class NavigationResult:
    status: Status  #: ``optimal`` when every robot reached its goal
    trajectories: tuple[tuple[XY, ...], ...]
    total: tuple[Number, ...]  #: executed cost vector (objective order), to final arrival
    first_plan: PlanResult | None  #: the first LCBS plan (what a deterministic run executes)
    replans: int
    seconds: float


# -- stage 2 --------------------------------------------------------------------------------
def executable_stage2(stage2: Stage2Choice | str) -> Stage2Choice:
    """``stage2`` parsed, if it returns one plan to execute (it takes an order); else raise
    :class:`InvalidProblem` (MO-CBS's frontier query without an order, BB-MO-CBS-k).

    >>> str(executable_stage2("anytime")), str(executable_stage2("lcbs"))
    ('anytime', 'lcbs')
    """
    choice = parse_stage2(stage2)
    if not choice.info.takes_order:
        raise InvalidProblem(
            f"stage 2 {choice} returns a Pareto set, not one plan to execute:"
            " choose a planner that takes an order"
        )
    return choice


def navigate(
    domain: Domain,
    context: str,
    starts: Sequence[XY],
    goals: Sequence[XY],
    *,
    slip: float = 0.0,
    seed: int = 0,
    limits: Limits | None = None,
    stage2: Stage2Choice | str = "lcbs",
) -> NavigationResult:
    """Stage 2: ``stage2`` (LCBS by default; any registry planner that takes an order) to the
    goals under ``context``'s order; replan after every deviation. ``status`` is the last
    plan's: ``optimal``, or ``feasible`` for an anytime plan stopped at its budget."""
    lim = limits or Limits()
    choice = executable_stage2(stage2)
    t0 = time.monotonic()
    order = domain.order_of(context)
    rng = random.Random(seed * 2 + 3)
    positions = tuple((int(x), int(y)) for x, y in starts)
    goals_t = tuple((int(x), int(y)) for x, y in goals)
    n = len(positions)
    trajs: list[list[XY]] = [[p] for p in positions]
    first: PlanResult | None = None
    replans = 0
    status = Status.OPTIMAL
    while True:
        remaining = lim.stage2_seconds - (time.monotonic() - t0)
        if remaining <= 0:
            status = Status.TIMEOUT
            break
        problem = MapfProblem(domain.grid, domain.costs, positions, goals_t)
        res = solve_stage2(
            problem,
            choice,
            order.ranks,
            time_limit=remaining,
            max_expansions=lim.max_expansions,
            config=lim.search,
        ).result
        if first is None:
            first = res
        status = res.status
        if not res.solved:
            break
        plan = pad_paths(res.paths)
        deviated = False
        for t in range(1, len(plan[0])):
            intended = tuple(p[t] for p in plan)
            positions = slip_step(domain.grid, positions, intended, slip, rng)
            for r in range(n):
                trajs[r].append(positions[r])
            if positions != intended:
                deviated = True
                break
        if not deviated:
            break
        replans += 1
        if replans > lim.max_replans:
            status = Status.TIMEOUT
            break
    total = executed_cost(domain, trajs, goals_t)
    return NavigationResult(
        status=status,
        trajectories=tuple(tuple(p) for p in trajs),
        total=total,
        first_plan=first,
        replans=replans,
        seconds=time.monotonic() - t0,
    )


def executed_cost(
    domain: Domain, trajectories: Sequence[Sequence[XY]], goals: Sequence[XY]
) -> tuple[Number, ...]:
    """Summed cost vector of executed trajectories, each up to its final arrival at its goal.

    A robot not at its goal at the end is charged its whole trajectory.
    """
    starts = tuple(p[0] for p in trajectories)
    problem = MapfProblem(domain.grid, domain.costs, starts, tuple(goals))
    total = [0] * domain.costs.n
    for p, g in zip(trajectories, goals, strict=True):
        end = len(p) - 1
        while end > 0 and p[end] == g and p[end - 1] == g:
            end -= 1
        for i, v in enumerate(recompute_quantised(problem, p[: end + 1])):
            total[i] += v  # whole quanta: the sum is exact (planner.costs)
    return domain.costs.to_units(total)
