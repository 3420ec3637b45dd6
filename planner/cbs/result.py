"""Result assembly of the CBS family: a :class:`planner.result.PlanResult` from a CT node.

Costs leave the search here: packed costs are unpacked by the strategy's environment into
quantised integer vectors (objective order), which become the cost model's units; cells
become ``(x, y)``; ``total`` is the componentwise sum of ``costs``.

>>> sorted(counters())[:3]
['bound_searches', 'bypasses', 'cardinal_conflicts']
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import fields
from typing import Protocol

from planner.budget import Budget
from planner.cbs.node import CTNode
from planner.costs import LexOrder
from planner.problem import MapfProblem
from planner.result import PlanResult, SearchStats, Status, StopReason

#: the fields of SearchStats the result fills itself
_MEASURED = ("seconds", "low_level_expansions")


def counters() -> dict[str, int]:
    """A search's counters, all zero: the :class:`SearchStats` fields it counts itself."""
    return {f.name: 0 for f in fields(SearchStats) if f.name not in _MEASURED}


class _Env(Protocol):
    horizon: int | None
    horizon_hits: int


class Solve(Protocol):
    """What a strategy of :mod:`planner.cbs.tree` holds about its solve."""

    problem: MapfProblem
    order: LexOrder
    budget: Budget
    stats: dict[str, int]
    t0: float  #: ``time.perf_counter()`` at the start

    @property
    def env(self) -> _Env: ...


def plan_result(
    s: Solve,
    status: Status,
    reason: StopReason,
    algorithm: str,
    unpack: Callable[[int], Sequence[int]],
    node: CTNode | None = None,
    bound: int | None = None,
) -> PlanResult:
    """The result of ``s``: ``node``'s plan when given, ``bound`` (packed) as the bound."""
    problem = s.problem
    cm = problem.costs
    common = dict(
        status=status,
        reason=reason,
        order=s.order.ranks,
        objective_names=cm.names,
        horizon=s.env.horizon,
        horizon_limited=s.env.horizon_hits > 0,
        stats=SearchStats(
            seconds=time.perf_counter() - s.t0,
            low_level_expansions=s.budget.expansions,
            **s.stats,
        ),
        lower_bound=None if bound is None else cm.to_units(unpack(bound)),
        algorithm=algorithm,
    )
    if node is None:
        return PlanResult(**common)  # type: ignore[arg-type]
    grid = problem.grid
    vecs = [unpack(c) for c in node.costs]
    total = tuple(sum(v[i] for v in vecs) for i in range(cm.n))
    return PlanResult(
        paths=tuple(tuple(grid.xy(c) for c in p) for p in node.paths),
        costs=tuple(cm.to_units(v) for v in vecs),
        total=cm.to_units(total),
        **common,  # type: ignore[arg-type]
    )
