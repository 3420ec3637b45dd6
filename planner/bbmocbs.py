"""BB-MO-CBS-k: branch-and-bound MO-CBS stopped after ``k`` solutions (Wang et al. 2024).

The paper uses it with ``k = 1``: one non-dominated joint plan, quickly.

Paper notation -> code
----------------------
* High-level node, split on the earliest conflict, child per Pareto-optimal path of the
  constrained agent, filtering by the solution set ``S``: the machinery of
  :mod:`planner.mocbs` (``_Search``), with the same NAMOA*-style low level
  (:func:`planner.mocbs.pareto_paths`).
* Branch and bound: instead of MO-CBS's product of all individual Pareto sets, the search
  starts from *one* root (each agent's lexicographically first Pareto-optimal path); the
  other Pareto-optimal paths enter only as children after splits. ``S`` bounds the search:
  a node weakly dominated by a solution is pruned.
* ``k``: the search stops as soon as ``|S| = k``.
* BB-MO-CBS has no preference order over the objectives: OPEN is ordered
  lexicographically in objective *index* order ``0, 1, .., n-1`` (a linear extension of
  dominance), which is what makes each solution non-dominated. ``result.order`` reports it.

Guarantee
---------
Every solution returned is Pareto-optimal. With ``k = 1`` the solution is the
lexicographic minimum under the index order (the LCBS argument: the lexicographically
first child path is always among the children, and lexicographic order is compatible with
summing vectors), so it is generally *not* the optimum under a context's order: that is the
baseline's point in the paper's Fig. 4. Termination as for MO-CBS; a budget stops the search
with status ``timeout`` (and the solutions found so far, if any).

Example
-------
>>> import numpy as np
>>> from planner.grid import Grid
>>> from planner.costs import CostModel, Objective
>>> from planner.problem import MapfProblem
>>> g = Grid.from_strings(["....", ".@@.", "...."])
>>> coral = np.zeros((3, 4)); coral[0, 1:3] = 1
>>> cm = CostModel(g, (Objective("time", np.ones((3, 4))), Objective("coral", coral)))
>>> p = MapfProblem(g, cm, starts=((0, 0),), goals=((3, 0),))
>>> bbmocbs(p, k=1).result.total   # non-dominated, time (objective 0) first
(3, 2)
"""

from __future__ import annotations

from collections.abc import Iterator

from planner.errors import InvalidProblem
from planner.mocbs import MoPlanResult, Vec, _Node, _Search
from planner.problem import MapfProblem


class _BranchAndBound(_Search):
    algorithm = "bbmocbs"

    def __init__(
        self,
        problem: MapfProblem,
        k: int,
        time_limit: float | None,
        max_expansions: int | None,
    ) -> None:
        super().__init__(problem, None, time_limit, max_expansions)
        self.want = k
        self.algorithm = f"bbmocbs-{k}"

    def roots(self, sets: list[list[tuple[Vec, tuple[int, ...]]]]) -> Iterator[_Node]:
        yield self.make(tuple(() for _ in range(self.k)), [s[0] for s in sets])

    def enough(self) -> bool:
        return len(self.sols) >= self.want

    def solved(self, complete: bool) -> bool:
        del complete  # k solutions (or all there are) answer the query
        return bool(self.sols)


def bbmocbs(
    problem: MapfProblem,
    k: int = 1,
    *,
    time_limit: float | None = None,
    max_expansions: int | None = None,
) -> MoPlanResult:
    """Up to ``k`` Pareto-optimal joint plans; ``result`` is the first one found."""
    if not isinstance(k, int) or k < 1:
        raise InvalidProblem(f"k must be a positive integer, got {k!r}")
    return _BranchAndBound(problem, k, time_limit, max_expansions).run()
