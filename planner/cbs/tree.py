"""The constraint-tree search of the CBS family, generic over a small strategy.

One best-first loop (Sharon et al. 2015, Alg. 1; libMultiRobotPlanning's ``cbs.hpp`` is
generic over an environment the same way) serves LCBS, scalarised CBS, MO-CBS and
BB-MO-CBS-k. What differs is the :class:`Strategy`:

* ``roots()``: the root node(s) (MO-CBS: one per combination of Pareto-optimal paths);
* ``key(node)``: the OPEN key, compared before the conflict count and FIFO order (LCBS:
  the packed lexicographic lower bound ``f``; MO-CBS: the packed joint vector, a linear
  extension of dominance);
* ``pruned(node)``: drop a popped node (MO-CBS: dominated by a found solution);
* ``conflict_free(node)``: record a solution (``None``), or return a node to split
  instead (LCBS settles a relaxed node into exact paths that may conflict again);
* ``finished()``: stop after a solution (LCBS: the first; BB-MO-CBS-k: ``k``);
* ``evaluate(node, f)``: :class:`Verdict` before splitting (LCBS classifies conflicts
  lazily and may raise the node's bound: it is then pushed back);
* ``expand(node)``: the children (splits, bypass or merge: :mod:`planner.cbs.lex`,
  :mod:`planner.mocbs`); ``release(node)``: the node leaves the loop.

Guarantee: the loop pops in non-decreasing ``key`` order when every child's key is at
least its parent's (both strategies' keys are lower bounds of the subtree). It stops with
``SOLVED`` (``finished()``), ``EXHAUSTED`` (OPEN empty, or the strategy raised
:class:`Unsolvable`), or the budget's reason; then ``bound`` is the least key of OPEN and
the node being expanded, a lower bound of every solution not yet found.
"""

from __future__ import annotations

import heapq
import itertools
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, fields
from enum import Enum
from typing import Any, Generic, Protocol, TypeVar

from planner.budget import Budget, BudgetExceeded
from planner.cbs.node import CTNode
from planner.problem import MapfProblem
from planner.result import SearchStats, StopReason

K = TypeVar("K")


class Verdict(Enum):
    """What the loop does with a popped node that has conflicts."""

    SPLIT = "split"  #: expand it now
    REPUSH = "repush"  #: its key rose: back onto OPEN
    DROP = "drop"  #: its subtree holds no solution


class Unsolvable(Exception):
    """Raised by a strategy that proved that no solution exists."""


#: the fields of SearchStats a solve does not count itself (the result measures them)
_MEASURED = ("seconds", "low_level_expansions")


class Solve:
    """What every strategy holds about its solve: the problem, order, budget, counters.

    ``stats`` has every counter of :class:`planner.result.SearchStats` a search counts,
    all zero at the start; ``t0`` is ``time.perf_counter()`` at the start.
    """

    def __init__(
        self,
        problem: MapfProblem,
        order: Sequence[int] | None,
        time_limit: float | None,
        max_expansions: int | None,
    ) -> None:
        self.problem = problem
        self.order = problem.costs.order(order)
        self.budget = Budget(time_limit, max_expansions)
        self.stats = {f.name: 0 for f in fields(SearchStats) if f.name not in _MEASURED}
        self.t0 = time.perf_counter()


class Strategy(Protocol[K]):
    """What a member of the CBS family supplies to :func:`best_first`."""

    budget: Budget
    stats: dict[str, int]
    #: expansions charged to the budget per generated CT node (MO-CBS: 1)
    node_charge: int

    def roots(self) -> Iterable[CTNode]: ...
    def key(self, node: CTNode) -> K: ...
    def pruned(self, node: CTNode) -> bool: ...
    def conflict_free(self, node: CTNode) -> CTNode | None: ...
    def finished(self) -> bool: ...
    def evaluate(self, node: CTNode, key: K) -> Verdict: ...
    def expand(self, node: CTNode) -> Iterable[CTNode]: ...
    def release(self, node: CTNode) -> None: ...


@dataclass(frozen=True)
class Stop(Generic[K]):
    """Why :func:`best_first` ended, and the proven lower bound on a budget stop."""

    reason: StopReason
    bound: K | None = None

    @property
    def exhausted(self) -> bool:
        """OPEN ran empty (or the strategy proved it would): every solution was found."""
        return self.reason is StopReason.EXHAUSTED


def best_first(s: Strategy[Any]) -> Stop[Any]:
    """Run the constraint tree of strategy ``s`` to a stop (module docstring)."""
    open_: list[tuple[Any, int, int, CTNode]] = []
    seq = itertools.count()
    stats, budget, charge = s.stats, s.budget, s.node_charge

    def push(node: CTNode) -> None:
        # OPEN order: the strategy's key, then fewest conflicts, then FIFO
        stats["ct_generated"] += 1
        if charge:
            budget.charge(charge)
        heapq.heappush(open_, (s.key(node), len(node.conflicts), next(seq), node))

    current = None
    try:
        for root in s.roots():
            push(root)
        while open_:
            f, _, _, node = heapq.heappop(open_)
            current = f
            stats["ct_expanded"] += 1
            budget.check()
            if s.pruned(node):
                continue
            if not node.conflicts:
                rest = s.conflict_free(node)
                if rest is None:
                    if s.finished():
                        return Stop(StopReason.SOLVED, f)
                    continue
                node = rest
            verdict = s.evaluate(node, f)
            if verdict is Verdict.SPLIT:
                for child in s.expand(node):
                    push(child)
            elif verdict is Verdict.REPUSH:
                s.release(node)  # a node holds no counts while on OPEN
                push(node)
                continue
            s.release(node)
            current = None
        return Stop(StopReason.EXHAUSTED)
    except Unsolvable:
        return Stop(StopReason.EXHAUSTED)
    except BudgetExceeded as exc:
        # each key bounds its subtree from below, and OPEN plus the node being expanded
        # hold every solution not yet found, so the least of their keys is a bound
        cands = [x[0] for x in open_[:1]] + ([current] if current is not None else [])
        return Stop(exc.reason, min(cands) if cands else None)
