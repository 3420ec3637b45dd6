"""Result assembly of the CBS family: a :class:`planner.result.PlanResult` from a CT node.

Costs leave the search here: quantised integer vectors (objective order) become the cost
model's units, cells become ``(x, y)``; ``total`` is the componentwise sum of ``costs``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

from planner.budget import Budget
from planner.problem import MapfProblem
from planner.result import PlanResult, SearchStats, Status, StopReason


def plan_result(
    problem: MapfProblem,
    status: Status,
    reason: StopReason,
    *,
    order: tuple[int, ...],
    budget: Budget,
    stats: dict[str, int],
    t0: float,
    horizon: int | None,
    horizon_limited: bool,
    algorithm: str,
    paths: Sequence[Sequence[int]] | None = None,
    vecs: Sequence[Sequence[int]] = (),
    lower_bound: Sequence[int] | None = None,
) -> PlanResult:
    """The result; ``paths`` (cells) and ``vecs`` (quantised, per agent) when solved."""
    cm = problem.costs
    common = dict(
        status=status,
        reason=reason,
        order=order,
        objective_names=cm.names,
        horizon=horizon,
        horizon_limited=horizon_limited,
        stats=SearchStats(
            seconds=time.perf_counter() - t0, low_level_expansions=budget.expansions, **stats
        ),
        lower_bound=None if lower_bound is None else cm.to_units(lower_bound),
        algorithm=algorithm,
    )
    if paths is None:
        return PlanResult(**common)  # type: ignore[arg-type]
    grid = problem.grid
    total = tuple(sum(v[i] for v in vecs) for i in range(cm.n))
    return PlanResult(
        paths=tuple(tuple(grid.xy(c) for c in p) for p in paths),
        costs=tuple(cm.to_units(v) for v in vecs),
        total=cm.to_units(total),
        **common,  # type: ignore[arg-type]
    )
