"""The one constraint-tree loop (planner.cbs.tree): order, stops and bound, on toy strategies;
and LCBS and MO-CBS, two strategies of it, agree where they must (one objective)."""

from __future__ import annotations

from hypothesis import given, settings

from planner.budget import Budget
from planner.cbs.conflicts import Conflict
from planner.cbs.node import CTNode
from planner.cbs.tree import Unsolvable, Verdict, best_first
from planner.constraints import Kind
from planner.lcbs import lcbs
from planner.mocbs import mocbs
from planner.result import Status, StopReason
from tests.instances import small_instances

_CONFLICT = [Conflict(Kind.VERTEX, 0, 1, 0, 0)]


def _node(cost: int, conflicted: bool) -> CTNode:
    return CTNode(
        (None,), (0,), ((0,),), (cost,), (cost,), (0,), {}, _CONFLICT if conflicted else []
    )


class _Toy:
    """An infinite binary tree: children cost +1 and +2; a node of cost ``goal`` is a solution."""

    def __init__(self, goal: int | None, max_expansions: int | None, unsolvable_at: int = -1):
        self.budget = Budget(None, max_expansions)
        self.stats = {"ct_expanded": 0, "ct_generated": 0}
        self.node_charge = 1
        self.goal = goal
        self.unsolvable_at = unsolvable_at
        self.popped: list[int] = []
        self.found: CTNode | None = None

    def roots(self):
        return [_node(3, True), _node(1, True)]

    def key(self, node):
        return node.total

    def pruned(self, node):
        self.popped.append(node.total)
        return False

    def conflict_free(self, node):
        self.found = node
        return None

    def finished(self):
        return self.found is not None

    def evaluate(self, node, key):
        return Verdict.SPLIT

    def expand(self, node):
        if node.total == self.unsolvable_at:
            raise Unsolvable
        for d in (1, 2):
            yield _node(node.total + d, node.total + d != self.goal)

    def release(self, node):
        pass


def test_pops_in_key_order_and_stops_at_the_first_solution():
    s = _Toy(goal=6, max_expansions=None)
    stop = best_first(s)
    assert stop.reason is StopReason.SOLVED and stop.bound == 6
    assert s.found is not None and s.found.total == 6
    assert s.popped == sorted(s.popped)
    assert s.stats["ct_expanded"] == len(s.popped)


def test_a_budget_stop_reports_the_least_key_still_open():
    s = _Toy(goal=None, max_expansions=40)
    stop = best_first(s)
    assert stop.reason is StopReason.EXPANSIONS and not stop.exhausted
    # every node not yet expanded costs at least the bound, and some node costs it
    assert stop.bound is not None and stop.bound <= max(s.popped) + 1
    assert stop.bound >= max(s.popped)


def test_unsolvable_and_an_empty_tree_are_exhausted():
    assert best_first(_Toy(goal=None, max_expansions=None, unsolvable_at=2)).exhausted
    empty = _Toy(goal=None, max_expansions=None)
    empty.roots = lambda: []  # type: ignore[method-assign]
    stop = best_first(empty)
    assert stop.exhausted and stop.bound is None


@settings(max_examples=25, deadline=None)
@given(small_instances(max_side=4, max_agents=3, max_objectives=1, values=(1, 2)))
def test_lcbs_and_mocbs_agree_on_one_objective(inst):
    # two strategies of one loop: with one objective the Pareto frontier is one point,
    # LCBS's optimum
    problem, order = inst
    lex = lcbs(problem, order, time_limit=60)
    mo = mocbs(problem, order, time_limit=60)
    assert lex.status is not Status.TIMEOUT and mo.result.status is not Status.TIMEOUT
    assert lex.status is mo.result.status
    if lex.status is Status.OPTIMAL:
        assert mo.frontier == (lex.total,)
        assert lex.total == mo.result.total
