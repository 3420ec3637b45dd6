"""The pairwise bound of the anytime planner (planner/anytime/bound.py) against brute force."""

from __future__ import annotations

from hypothesis import event, given, settings

from planner import CostModel, Grid, MapfProblem
from planner.anytime.bound import conflicting_pairs, pairwise_bound
from planner.anytime.distance import DistanceTables
from planner.budget import Budget
from planner.lastar import LowLevelEnv
from tests.instances import small_instances
from tests.oracle import oracle_total


def key(vec, order):
    return tuple(float(vec[i]) for i in order)


@settings(max_examples=80, deadline=None)
@given(small_instances(max_side=5, max_agents=3))
def test_pairwise_bound_lies_between_the_solo_sum_and_the_bruteforce_optimum(inst):
    problem, order = inst
    env = LowLevelEnv(problem.grid, problem.costs.order(order), problem.costs)
    tables = DistanceTables(env)
    if any(
        int(tables.row(g)[s]) == tables.unreachable
        for s, g in zip(problem.start_cells, problem.goal_cells, strict=True)
    ):
        return  # a robot alone cannot arrive: there is no bound to speak of
    pb = pairwise_bound(problem, env, tables, Budget(None, 200_000))
    cm = problem.costs
    best = oracle_total(problem, order)
    if pb.infeasible:
        assert best is None
        event("infeasible pair")
        return
    assert key(pb.bound, order) >= key(pb.solo, order)
    if best is not None:
        assert key(cm.to_units(pb.bound), order) <= key(best, order)
        event("raised" if pb.bound != pb.solo else "solo")


def test_head_on_robots_in_a_corridor_with_a_bay_raise_the_bound_to_the_optimum():
    grid = Grid.from_strings([".....", "..@@@"])
    p = MapfProblem(grid, CostModel.unit(grid), ((0, 0), (4, 0)), ((4, 0), (0, 0)))
    env = LowLevelEnv(grid, p.costs.order(), p.costs)
    pb = pairwise_bound(p, env, DistanceTables(env), Budget(None, 100_000))
    best = oracle_total(p, (0,))
    assert pb.solo == (8,) and best is not None and pb.bound == (int(best[0]),) and best[0] > 8


def test_robots_that_never_meet_leave_the_bound_at_the_solo_sum():
    grid = Grid.from_strings(["....", "@@@@", "...."])
    p = MapfProblem(grid, CostModel.unit(grid), ((0, 0), (0, 2)), ((3, 0), (3, 2)))
    env = LowLevelEnv(grid, p.costs.order(), p.costs)
    pb = pairwise_bound(p, env, DistanceTables(env), Budget(None, 100_000))
    assert pb.bound == pb.solo == (6,) and pb.pairs_found == 0


def test_conflicting_pairs_sees_vertex_swap_and_parked_conflicts():
    assert conflicting_pairs([(0, 1, 2), (3, 2, 1)]) == [(0, 1)]  # a swap at t=1
    assert conflicting_pairs([(0, 1), (2, 1)]) == [(0, 1)]  # vertex
    assert conflicting_pairs([(5,), (4, 5, 6)]) == [(0, 1)]  # through a parked robot
    assert conflicting_pairs([(0, 1), (2, 3)]) == []
