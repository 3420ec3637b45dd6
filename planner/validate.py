"""The one independent validator of joint plans, shared by the CLI, the service and tests.

It knows nothing of how a plan was found: it re-derives everything from the problem.
Checks: every path starts at its start and ends at its goal; every step is a wait or a
4-connected move onto a free, in-bounds cell; no two robots share a cell at a time
(vertex), swap along an edge (swap), or meet a robot that has already parked at its goal
(stay-at-goal); and, when given, the claimed per-robot cost vectors equal the costs
recomputed from the layers under the cost convention of :mod:`planner.costs`. The conflict
checks are linear in the robots per time step (cells and moves are hashed), so plans of
hundreds of robots validate in well under a second.

Cost arithmetic: the planners' one, quantised in one place. Each action cost is read from
the layer and rounded to the quantum by :func:`planner.costs.quantise` (a no-op on integer
layers); the path cost is the exact integer sum. A claimed cost is rounded to the same
quantum and must then be *equal*: no tolerance that grows with the path length, and a
claim computed in unquantised real arithmetic (``44 / 3`` for 44 steps on a layer of 1/3)
is off by up to half a quantum per step and is rejected, naming both figures.

Example
-------
>>> from planner.grid import Grid
>>> from planner.costs import CostModel
>>> from planner.problem import MapfProblem
>>> g = Grid.from_strings(["..."])
>>> p = MapfProblem(g, CostModel.unit(g), ((0, 0), (2, 0)), ((2, 0), (0, 0)))
>>> [v.kind for v in validate_plan(p, [[(0, 0), (1, 0), (2, 0)], [(2, 0), (1, 0), (0, 0)]])]
['vertex']
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from planner.costs import CostModel, Number, quantise
from planner.errors import PlannerError
from planner.grid import XY
from planner.problem import MapfProblem


@dataclass(frozen=True)
class Violation:
    kind: str  #: start, goal, bounds, obstacle, move, vertex, swap, stay-at-goal, cost, count
    message: str
    robots: tuple[int, ...] = ()
    time: int | None = None


class InvalidPlan(PlannerError):
    """Raised by :func:`check_plan` with the list of violations."""

    def __init__(self, violations: Sequence[Violation]) -> None:
        super().__init__("; ".join(v.message for v in violations[:5]))
        self.violations = tuple(violations)


def recompute_quantised(problem: MapfProblem, path: Sequence[XY]) -> tuple[int, ...]:
    """Cost vector of one path in whole quanta (objective order), from the layers directly.

    >>> import numpy as np
    >>> from planner.grid import Grid
    >>> from planner.costs import CostModel, Objective
    >>> g = Grid.from_strings(["..."])
    >>> third = CostModel(g, (Objective("third", np.full((1, 3), 1 / 3)),))
    >>> p = MapfProblem(g, third, ((0, 0),), ((2, 0),))
    >>> path = [(0, 0), (1, 0), (2, 0)]
    >>> recompute_quantised(p, path), recompute_costs(p, path)
    ((666666,), (0.666666,))
    """
    objs = problem.costs.objectives
    scale = problem.costs.scale
    total = [0] * len(objs)
    for (ax, ay), (bx, by) in zip(path, path[1:], strict=False):
        wait = (ax, ay) == (bx, by)
        for i, o in enumerate(objs):
            if wait and o.wait_cost is not None:
                total[i] += quantise(float(o.wait_cost), scale)
            else:
                total[i] += quantise(float(o.layer[by, bx]), scale)
    return tuple(total)


def recompute_costs(problem: MapfProblem, path: Sequence[XY]) -> tuple[Number, ...]:
    """Cost vector of one path (objective order, layer units): :func:`recompute_quantised`
    converted by :meth:`planner.costs.CostModel.to_units`."""
    return problem.costs.to_units(recompute_quantised(problem, path))


def validate_plan(
    problem: MapfProblem,
    paths: Sequence[Sequence[Sequence[int]]],
    costs: Sequence[Sequence[Number]] | None = None,
) -> list[Violation]:
    """All violations of ``paths`` (and of the claimed ``costs``); empty when valid.

    Claimed costs are compared in whole quanta (see the module docstring): equal after
    rounding to the quantum, which on integer layers is exact equality.
    """
    out: list[Violation] = []
    grid = problem.grid
    k = problem.num_agents
    if len(paths) != k:
        return [Violation("count", f"{len(paths)} paths for {k} robots")]
    plans: list[list[XY]] = [[(int(c[0]), int(c[1])) for c in p] for p in paths]
    for i, p in enumerate(plans):
        if not p:
            out.append(Violation("start", f"robot {i}: empty path", (i,)))
            continue
        if p[0] != problem.starts[i]:
            out.append(
                Violation("start", f"robot {i}: starts at {p[0]}, not {problem.starts[i]}", (i,), 0)
            )
        if p[-1] != problem.goals[i]:
            out.append(
                Violation("goal", f"robot {i}: ends at {p[-1]}, not {problem.goals[i]}", (i,))
            )
        for t, xy in enumerate(p):
            if not grid.in_bounds(xy):
                out.append(
                    Violation("bounds", f"robot {i}: {xy} outside the map at t={t}", (i,), t)
                )
            elif not grid.is_free(xy):
                out.append(
                    Violation("obstacle", f"robot {i}: {xy} is an obstacle at t={t}", (i,), t)
                )
        for t in range(len(p) - 1):
            (ax, ay), (bx, by) = p[t], p[t + 1]
            if abs(ax - bx) + abs(ay - by) > 1:
                out.append(
                    Violation(
                        "move", f"robot {i}: illegal move {p[t]}->{p[t + 1]} at t={t}", (i,), t
                    )
                )
    if any(not p for p in plans):
        return out
    horizon = max(len(p) for p in plans)

    def at(i: int, t: int) -> XY:
        p = plans[i]
        return p[t] if t < len(p) else p[-1]

    for t in range(horizon):
        seen: dict[XY, int] = {}
        for i in range(k):
            xy = at(i, t)
            j = seen.get(xy)
            if j is not None:
                parked = [r for r in (i, j) if t >= len(plans[r]) - 1]
                kind = "stay-at-goal" if parked else "vertex"
                out.append(Violation(kind, f"robots {j} and {i} both at {xy} at t={t}", (j, i), t))
            else:
                seen[xy] = i
        if t + 1 < horizon:
            # swaps in O(k) per step: index the moves ``a -> b`` at t, look up the reverse
            moves: dict[tuple[XY, XY], list[int]] = {}
            for i in range(k):
                a, b = at(i, t), at(i, t + 1)
                if a != b:
                    moves.setdefault((a, b), []).append(i)
            pairs = sorted(
                (i, j)
                for (a, b), movers in moves.items()
                for i in movers
                for j in moves.get((b, a), ())
                if i < j
            )
            for i, j in pairs:  # the order of the former all-pairs scan: i, then j
                out.append(
                    Violation(
                        "swap",
                        f"robots {i} and {j} swap {at(i, t)}<->{at(j, t)} at t={t}",
                        (i, j),
                        t,
                    )
                )
    if costs is not None:
        if len(costs) != k:
            out.append(Violation("cost", f"{len(costs)} cost vectors for {k} robots"))
        else:
            cm = problem.costs
            for i, claimed in enumerate(costs):
                real_q = recompute_quantised(problem, plans[i])
                real = cm.to_units(real_q)
                if len(claimed) != len(real) or _quanta(cm, claimed) != real_q:
                    out.append(
                        Violation(
                            "cost",
                            f"robot {i}: claimed cost {list(claimed)}, recomputed {list(real)}",
                            (i,),
                        )
                    )
    return out


def _quanta(cm: CostModel, claimed: Sequence[Number]) -> tuple[int, ...] | None:
    """``claimed`` in whole quanta, or ``None`` when it is not a finite cost vector."""
    try:
        return cm.quantised(claimed)
    except (OverflowError, ValueError, TypeError):
        return None


def check_plan(
    problem: MapfProblem,
    paths: Sequence[Sequence[Sequence[int]]],
    costs: Sequence[Sequence[Number]] | None = None,
) -> None:
    """Raise :class:`InvalidPlan` unless ``paths`` (and ``costs``) are valid."""
    bad = validate_plan(problem, paths, costs)
    if bad:
        raise InvalidPlan(bad)
