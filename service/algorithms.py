"""The algorithm registry: which planner families ``/plan?algorithm=`` may name, and which run."""

from __future__ import annotations

from schemas.plan import Algorithm, AlgorithmInfo

REGISTRY: dict[Algorithm, AlgorithmInfo] = {
    a.name: a
    for a in (
        AlgorithmInfo(
            name=Algorithm.LCBS,
            available=True,
            description="lexicographic CBS: optimal under the requested order",
        ),
        AlgorithmInfo(
            name=Algorithm.CBS,
            available=True,
            description="sum-of-costs CBS on the first objective alone",
        ),
        AlgorithmInfo(
            name=Algorithm.SCALARIZED,
            available=False,
            description="CBS on a weighted sum of the objectives (baseline; not yet built)",
        ),
        AlgorithmInfo(
            name=Algorithm.MOCBS,
            available=False,
            description="multi-objective CBS, Pareto front (baseline; not yet built)",
        ),
        AlgorithmInfo(
            name=Algorithm.BBMOCBS_K,
            available=False,
            description="BB-MO-CBS-k, k Pareto solutions (baseline; not yet built)",
        ),
    )
}


def available() -> list[str]:
    return [a.value for a, info in REGISTRY.items() if info.available]
