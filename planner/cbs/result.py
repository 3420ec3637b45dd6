"""Result assembly of the CBS family: a :class:`planner.result.PlanResult` from a CT node.

Costs leave the search here: packed costs are unpacked by the strategy's environment into
quantised integer vectors (objective order), which become the cost model's units; cells
become ``(x, y)``; ``total`` is the componentwise sum of ``costs``.
"""

from __future__ import annotations

import time

from planner.cbs.node import CTNode
from planner.cbs.pareto import MoEnv
from planner.cbs.tree import Solve
from planner.lastar import LowLevelEnv
from planner.result import PlanResult, SearchStats, Status, StopReason


def plan_result(
    s: Solve,
    env: LowLevelEnv | MoEnv,
    status: Status,
    reason: StopReason,
    algorithm: str,
    node: CTNode | None = None,
    bound: int | None = None,
) -> PlanResult:
    """The result of ``s``: ``node``'s plan when given, ``bound`` (packed) as the bound."""
    # LCBS's packing (planner.costs.Packing) or MO-CBS's (MoEnv): packed -> quantised
    unpack = env.unpack if isinstance(env, MoEnv) else env.packing.unpack
    problem = s.problem
    cm = problem.costs
    common = dict(
        status=status,
        reason=reason,
        order=s.order.ranks,
        objective_names=cm.names,
        horizon=env.horizon,
        horizon_limited=env.horizon_hits > 0,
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
