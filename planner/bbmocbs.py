"""BB-MO-CBS-k: branch-and-bound MO-CBS stopped after ``k`` solutions (Wang et al. 2024).

The paper uses it with ``k = 1``: one non-dominated joint plan, quickly.

Paper notation -> code
----------------------
* High-level node, split on the earliest conflict, child per Pareto-optimal plan of the
  constrained (meta-)agent, filtering by the solution set ``S``: the machinery of
  :mod:`planner.mocbs` (``ParetoSearch``), with the same NAMOA*-style low levels
  (:func:`planner.mocbs.pareto_paths`, and :func:`planner.mocbs.pareto_joint` for a
  merged meta-agent).
* Branch and bound, ``k = 1``: instead of MO-CBS's product of all individual Pareto sets,
  the search starts from *one* root (each agent's lexicographically first Pareto-optimal
  path); the other Pareto-optimal paths enter only as children after splits. ``S`` bounds
  the search: a node weakly dominated by a solution is pruned.
* ``k > 1``: the search starts from MO-CBS's roots (the product of the Pareto sets). The
  single root cannot give a second solution that is Pareto-optimal: an agent that never
  conflicts only ever uses its first path, so a plan needing its second one is never
  generated and a dominated plan can be returned instead (``tests/test_mocbs_oracle.py``
  found such a draw: second solution ``(6, 5)`` while ``(6, 4)`` exists).
* ``k``: the search stops as soon as ``|S| = k``.
* BB-MO-CBS has no preference order over the objectives: OPEN is ordered
  lexicographically in objective *index* order ``0, 1, .., n-1`` (a linear extension of
  dominance), which is what makes each solution non-dominated. ``result.order`` reports it.

Guarantee
---------
Every solution returned is Pareto-optimal, and ``k`` of them are returned unless the whole
frontier has fewer points. With ``k = 1`` the solution is the lexicographic minimum under
the index order (the LCBS argument: the lexicographically first child plan is always among
the children, lexicographic order is compatible with summing vectors, and nothing is
filtered before the first solution), so it is generally *not* the optimum under a
context's order: that is the baseline's point in the paper's Fig. 4. With ``k > 1`` the
solutions are the first ``k`` points of MO-CBS's frontier in index order.

Termination as for MO-CBS, with zero-cost plateaus and on infeasible instances too: the
same meta-agent merging (``merge_threshold`` splits between two groups, then one joint
multi-objective search) makes the constraint tree finite, so the search ends with ``k``
solutions, all there are, or a proof of infeasibility. A budget stops it first with status
``timeout`` (and the solutions found so far, if any); a user-set ``horizon`` is honoured and
reported as in :mod:`planner.mocbs`.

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

from planner.cbs.node import CTNode
from planner.errors import InvalidProblem
from planner.mocbs import DEFAULT_MERGE_THRESHOLD, MoPlanResult, ParetoSearch, Vec
from planner.problem import MapfProblem


class _BranchAndBound(ParetoSearch):
    algorithm = "bbmocbs"

    def __init__(
        self,
        problem: MapfProblem,
        k: int,
        time_limit: float | None,
        max_expansions: int | None,
        merge_threshold: int,
        horizon: int | None,
    ) -> None:
        super().__init__(problem, None, time_limit, max_expansions, merge_threshold, horizon)
        self.want = k
        self.algorithm = f"bbmocbs-{k}"

    def root_nodes(self, sets: list[list[tuple[Vec, tuple[int, ...]]]]) -> Iterator[CTNode]:
        if self.want == 1:
            yield self.make([s[0] for s in sets])
        else:  # see the module docstring: one root would lose Pareto-optimality
            yield from super().root_nodes(sets)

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
    merge_threshold: int = DEFAULT_MERGE_THRESHOLD,
    horizon: int | None = None,
) -> MoPlanResult:
    """Up to ``k`` Pareto-optimal joint plans; ``result`` is the first one found.

    Finite on every instance, by the meta-agent merging of :mod:`planner.mocbs`
    (``merge_threshold``, ``horizon`` as there).
    """
    if not isinstance(k, int) or k < 1:
        raise InvalidProblem(f"k must be a positive integer, got {k!r}")
    return _BranchAndBound(problem, k, time_limit, max_expansions, merge_threshold, horizon).run()
