"""LA* and the exact packing of lexicographic vectors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner import CostModel, Grid, InvalidProblem, Objective
from planner.budget import Budget, BudgetExceeded
from planner.constraints import AgentConstraints, Constraint, Kind
from planner.costs import Packing
from planner.lastar import LowLevelEnv, plan_single
from tests.test_kernel import worlds


def _cm(n: int, vmax: int = 9) -> CostModel:
    g = Grid.from_strings(["...", "..."])
    return CostModel(g, tuple(Objective(f"o{i}", np.full((2, 3), vmax)) for i in range(n)))


@given(st.data())
def test_packing_is_an_order_isomorphism(data):
    n = data.draw(st.integers(1, 4))
    cm = _cm(n)
    order = cm.order(data.draw(st.permutations(list(range(n)))))
    pk = Packing(cm, order)
    vec = st.lists(st.integers(0, 10**9), min_size=n, max_size=n)
    a, b = data.draw(vec), data.draw(vec)
    pa, pb = pk.pack(a), pk.pack(b)
    assert pk.unpack(pa) == tuple(a) and pk.unpack(pb) == tuple(b)
    assert (pa < pb) == (order.key(a) < order.key(b))
    assert pk.unpack(pa + pb) == tuple(x + y for x, y in zip(a, b, strict=True))


def test_bad_orders_and_layers_are_rejected():
    cm = _cm(2)
    with pytest.raises(InvalidProblem, match="permutation"):
        cm.order((0, 0))
    with pytest.raises(InvalidProblem, match="non-negative"):
        Objective("x", -np.ones((2, 2)))
    with pytest.raises(InvalidProblem, match="map is"):
        CostModel(Grid.from_strings(["..."]), (Objective("x", np.ones((2, 2))),))


def test_float_layers_are_quantised_and_reported_in_units():
    g = Grid.from_strings(["..."])
    cm = CostModel(g, (Objective("e", np.array([[0.5, 0.25, 0.125]])),))
    assert cm.scale == 1_000_000
    assert cm.to_units(cm.action_cost(0, 1)) == (0.25,)


def _env():
    g = Grid.from_strings(["....", "....", "...."])
    return g, LowLevelEnv(g, CostModel.unit(g).order())


def test_constraints_are_respected_and_waiting_is_used():
    g, env = _env()
    s, t = g.cell((0, 0)), g.cell((2, 0))
    free = plan_single(env, s, t)
    assert free is not None and len(free.cells) == 3
    cons = AgentConstraints.compile(
        [
            Constraint(Kind.VERTEX, 0, 1, g.cell((1, 0))),
            Constraint(Kind.VERTEX, 0, 1, g.cell((0, 1))),
        ],
        g.size,
        t,
    )
    p = plan_single(env, s, t, cons)
    assert p is not None and p.cells[1] == s and len(p.cells) == 4


def test_goal_constraint_after_arrival_forces_a_later_finish():
    g, env = _env()
    s, t = g.cell((0, 0)), g.cell((1, 0))
    cons = AgentConstraints.compile([Constraint(Kind.VERTEX, 0, 5, t)], g.size, t)
    p = plan_single(env, s, t, cons)
    assert p is not None and len(p.cells) - 1 > 5 and p.cells[5] != t


def test_unreachable_goal_ends_without_wandering_through_time():
    g = Grid.from_strings(["..@.."])
    env = LowLevelEnv(g, CostModel.unit(g).order())
    assert plan_single(env, 0, 4) is None
    # blocked by a range constraint on the only way: finite search, no path
    g2 = Grid.from_strings(["....."])
    env2 = LowLevelEnv(g2, CostModel.unit(g2).order())
    cons = AgentConstraints.compile([Constraint(Kind.RANGE, 0, 1, 2)], g2.size, 4)
    budget = Budget(max_expansions=100_000)
    assert plan_single(env2, 0, 4, cons, budget=budget) is None
    assert budget.expansions < 1000


def test_budget_stops_the_search():
    g = Grid(np.ones((40, 40), dtype=bool))
    env = LowLevelEnv(g, CostModel.unit(g).order())
    with pytest.raises(BudgetExceeded):
        plan_single(env, 0, g.size - 1, budget=Budget(max_expansions=10))


@settings(max_examples=100, deadline=None)
@given(worlds())
def test_packed_steps_are_the_packed_cost_vectors(world):
    """Each cell's packed step (whole int64 arrays or Python integers, whichever the
    packing takes) is :meth:`Packing.pack` of its cost vector with one action, and
    ``Packing.tiers`` holds the same vector, in rank order (the action count last)."""
    grid, cm, order, _ = world
    pk = Packing(cm, order)
    assert pk.hidden_time == (
        not any(min(cm.move[i]) > 0 and min(cm.wait[i]) > 0 for i in range(cm.n))
    )
    move, wait = pk.tiers
    for c in range(grid.size):
        for packed, table, tiers in ((pk.move, cm.move, move), (pk.wait, cm.wait, wait)):
            vec = [table[i][c] for i in range(cm.n)]
            assert packed[c] == pk.pack(vec, actions=1)
            want = [vec[i] for i in order.ranks] + ([1] if pk.hidden_time else [])
            assert tiers[c].tolist() == want
