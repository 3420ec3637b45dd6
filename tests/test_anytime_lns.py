"""The LNS machinery of the anytime planner: reservation views, the stalled polish."""

from __future__ import annotations

import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner import CostModel, Grid
from planner.anytime.prioritized import Stalled, first_plan
from planner.anytime.reservation import Reservation
from planner.budget import Budget, BudgetExceeded
from planner.constraints import AgentConstraints
from planner.lastar import LowLevelEnv, plan_single_python

GRID = Grid.from_strings(["....", ".@..", "....", "..@."])


def copied(r: Reservation, goal: int) -> AgentConstraints:
    """The constraints as frozen copies, built from the paths alone (the definition)."""
    s = r.size
    vertex = {t * s + v for p in r.paths.values() for t, v in enumerate(p)}
    edge = {
        ((t - 1) * s + v) * s + p[t - 1]
        for p in r.paths.values()
        for t, v in enumerate(p)
        if t and p[t - 1] != v
    }
    parked = {p[-1]: len(p) - 1 for p in r.paths.values()}
    last = max((len(p) - 1 for p in r.paths.values()), default=-1)
    goal_last = max((t for t in range(last + 1) if t * s + goal in vertex), default=-1)
    return AgentConstraints(s, frozenset(vertex), frozenset(edge), parked, -1, last, goal_last)


walks = st.lists(st.integers(0, 4), min_size=1, max_size=8)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 3), st.integers(0, 15), walks), max_size=12))
def test_a_reservation_view_equals_the_copied_constraints_and_plans_alike(ops):
    """After any adds and removes, the live view holds exactly the copied sets, and LA*
    (the Python search; the kernel is checked against it elsewhere) finds the same path."""
    env = LowLevelEnv(GRID, CostModel.unit(GRID).order())
    r = Reservation(GRID.size)
    free = [c for c in range(GRID.size) if GRID.neighbors[c]]
    for agent, start, moves in ops:
        if agent in r.paths:
            r.remove(agent)
            continue
        v = free[start % len(free)]
        path = [v]
        for m in moves:  # a walk: stay, or step to a neighbour
            nb = GRID.neighbors[v]
            v = v if m == 4 or not nb else nb[m % len(nb)]
            path.append(v)
        if path[-1] in r.parked:  # goals stay distinct, as in MAPF
            continue
        r.add(agent, path)
        goal = free[(start * 7 + 3) % len(free)]
        view, ref = r.constraints(goal), copied(r, goal)
        assert set(view.vertex) == ref.vertex and set(view.edge) == ref.edge
        assert dict(view.ranges) == ref.ranges
        assert (view.last_time, view.goal_vertex_last) == (ref.last_time, ref.goal_vertex_last)
        s = free[(start * 5 + 1) % len(free)]
        assert plan_single_python(env, s, goal, view) == plan_single_python(env, s, goal, ref)


def test_first_plan_gives_up_past_max_failures_and_else_runs_to_its_budget():
    """A 1x3 corridor where the robots must pass each other: prioritised planning fails."""
    grid = Grid.from_strings(["..."])
    env = LowLevelEnv(grid, CostModel.unit(grid).order())
    starts, goals = (0, 2), (2, 1)
    alone = [plan_single_python(env, s, g) for s, g in zip(starts, goals, strict=True)]
    solo = [p for p in alone if p is not None]
    with pytest.raises(Stalled):
        first_plan(env, starts, goals, (0, 1), solo, random.Random(0), None, max_failures=0)
    with pytest.raises(BudgetExceeded):
        first_plan(env, starts, goals, (0, 1), solo, random.Random(0), Budget(None, 5_000))
