"""The pairwise bound of the anytime planner (planner/anytime/bound.py) against brute force."""

from __future__ import annotations

from hypothesis import event, given, settings

from planner import CostModel, Grid, MapfProblem
from planner.anytime.bound import conflict_groups, conflicting_pairs, group_bound, pairwise_bound
from planner.anytime.distance import DistanceTables
from planner.budget import Budget
from planner.lastar import LowLevelEnv
from tests.instances import small_instances
from tests.oracle import oracle_total


def key(vec, order):
    return tuple(float(vec[i]) for i in order)


def assert_between(b, problem: MapfProblem, order, best, what: str) -> None:
    """``b`` (a pairwise or group bound) is infeasible only where brute force finds no
    plan, and otherwise lies between the solo sum and the brute-force optimum ``best``."""
    if b.infeasible:
        assert best is None
        event(f"infeasible {what}")
        return
    assert key(b.bound, order) >= key(b.solo, order)
    if best is not None:
        assert key(problem.costs.to_units(b.bound), order) <= key(best, order)
        event("raised" if b.bound != b.solo else "solo")


def arrivable(problem: MapfProblem, order) -> tuple[LowLevelEnv, DistanceTables] | None:
    """The low level and distance tables of ``problem``, or ``None`` if a robot alone
    cannot reach its goal."""
    env = LowLevelEnv(problem.grid, problem.costs.order(order), problem.costs)
    tables = DistanceTables(env)
    if any(
        int(tables.row(g)[s]) == tables.unreachable
        for s, g in zip(problem.start_cells, problem.goal_cells, strict=True)
    ):
        return None
    return env, tables


@settings(max_examples=80, deadline=None)
@given(small_instances(max_side=5, max_agents=3))
def test_pairwise_bound_lies_between_the_solo_sum_and_the_bruteforce_optimum(inst):
    problem, order = inst
    world = arrivable(problem, order)
    if world is None:
        return  # a robot alone cannot arrive: there is no bound to speak of
    env, tables = world
    pb = pairwise_bound(problem, env, tables, Budget(None, 200_000))
    assert_between(pb, problem, order, oracle_total(problem, order), "pair")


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


@settings(max_examples=60, deadline=None)
@given(small_instances(max_side=5, max_agents=3))
def test_group_bound_lies_between_the_solo_sum_and_the_bruteforce_optimum(inst):
    problem, order = inst
    world = arrivable(problem, order)
    if world is None:
        return  # a robot alone cannot arrive: there is no bound to speak of
    env, tables = world
    best = oracle_total(problem, order)
    # groups of two (a partition, several groups) and of eight (the whole team), and a
    # budget so small that groups stop on it and give LCBS's CT bound instead
    for sizes, cap in (((2,), 200_000), ((8,), 200_000), ((2, 8), 30)):
        gb = group_bound(problem, env, tables, Budget(None, cap), sizes=sizes)
        assert_between(gb, problem, order, best, "group")


def test_three_robots_through_one_gap_lift_the_group_bound_above_the_matching():
    # robots 0 and 1 queue behind each other through the gap while 2 comes the other way:
    # a matching counts one pair's increase, the group of three counts all of it
    grid = Grid.from_strings(["......", "@@.@@@", "......"])
    starts, goals = ((0, 0), (1, 0), (2, 2)), ((2, 2), (3, 2), (0, 0))
    p = MapfProblem(grid, CostModel.unit(grid), starts, goals)
    env = LowLevelEnv(grid, p.costs.order(), p.costs)
    tables = DistanceTables(env)
    pb = pairwise_bound(p, env, tables, Budget(None, 200_000))
    gb = group_bound(p, env, tables, Budget(None, 200_000))
    best = oracle_total(p, (0,))
    assert best is not None and gb.size == 32 and gb.solved == gb.groups == 1
    assert pb.bound < gb.bound == (int(best[0]),)


def test_conflict_groups_partition_the_conflicting_robots_within_the_size():
    pairs = [(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (6, 7), (7, 8)]
    for size in (2, 3, 4, 8):
        groups = conflict_groups(9, pairs, size)
        members = [a for g in groups for a in g]
        assert len(members) == len(set(members)) and set(members) <= set(range(9))
        assert all(2 <= len(g) <= size for g in groups)
        # a group is connected in the conflict graph (it grew along conflicts)
        for g in groups:
            inside = {(i, j) for i, j in pairs if i in g and j in g}
            assert len(inside) >= len(g) - 1


def test_groups_stopped_on_their_budget_still_bound_by_lcbs_ct_bound():
    """A group whose LCBS stops on its budget adds its CT bound ``min f``: above the solo
    sum, never above the brute-force optimum."""
    grid = Grid.from_strings(["......", "@@.@@@", "......"])
    starts, goals = ((0, 0), (1, 0), (2, 2)), ((2, 2), (3, 2), (0, 0))
    p = MapfProblem(grid, CostModel.unit(grid), starts, goals)
    env = LowLevelEnv(grid, p.costs.order(), p.costs)
    tables = DistanceTables(env)
    best = oracle_total(p, (0,))
    assert best is not None
    for cap in (400, 1000):
        gb = group_bound(p, env, tables, Budget(None, cap))
        assert gb.groups == 1 and gb.solved == 0  # stopped on the budget, not proved
        assert gb.solo < gb.bound <= (int(best[0]),)
