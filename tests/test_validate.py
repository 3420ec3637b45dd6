"""The validator rejects hand-made bad plans of every kind and accepts good ones."""

from __future__ import annotations

import numpy as np
import pytest

from planner import CostModel, Grid, InvalidPlan, MapfProblem, Objective, check_plan, validate_plan


@pytest.fixture()
def problem() -> MapfProblem:
    grid = Grid.from_strings(["....", ".@..", "...."])
    layer = np.arange(12, dtype=float).reshape(3, 4)
    cm = CostModel(grid, (Objective("time", np.ones((3, 4))), Objective("risk", layer)))
    return MapfProblem(grid, cm, ((0, 0), (3, 0)), ((2, 0), (3, 2)))


GOOD = [[(0, 0), (1, 0), (2, 0)], [(3, 0), (3, 1), (3, 2)]]


def kinds(problem, paths, costs=None):
    return {v.kind for v in validate_plan(problem, paths, costs)}


def test_good_plan_passes_with_recomputed_costs(problem):
    # time: 2 moves each; risk: layer values of the cells entered
    costs = [(2, 1 + 2), (2, 7 + 11)]
    assert validate_plan(problem, GOOD, costs) == []
    check_plan(problem, GOOD, costs)


def test_wrong_start_and_goal(problem):
    assert kinds(problem, [[(1, 0), (2, 0)], GOOD[1]]) == {"start"}
    assert kinds(problem, [[(0, 0), (1, 0)], GOOD[1]]) == {"goal"}


def test_illegal_moves(problem):
    assert "move" in kinds(problem, [[(0, 0), (2, 0)], GOOD[1]])  # jump
    assert "move" in kinds(problem, [[(0, 0), (1, 1), (2, 0)], GOOD[1]])  # diagonal
    assert "obstacle" in kinds(problem, [[(0, 0), (0, 1), (1, 1), (2, 1), (2, 0)], GOOD[1]])
    assert "bounds" in kinds(problem, [[(0, 0), (0, -1), (0, 0), (1, 0), (2, 0)], GOOD[1]])


def test_vertex_conflict(problem):
    a = [(0, 0), (1, 0), (2, 0)]
    b = [(3, 0), (2, 0), (2, 1), (3, 1), (3, 2)]
    assert "vertex" not in kinds(problem, [a, b])
    a2 = [(0, 0), (1, 0), (1, 0), (2, 0)]
    b2 = [(3, 0), (2, 0), (1, 0), (1, 1)]
    assert kinds(problem, [a2, b2]) >= {"vertex"}


def test_swap_conflict():
    grid = Grid.from_strings(["..."])
    p = MapfProblem(grid, CostModel.unit(grid), ((0, 0), (1, 0)), ((1, 0), (0, 0)))
    assert kinds(p, [[(0, 0), (1, 0)], [(1, 0), (0, 0)]]) == {"swap"}


def test_stay_at_goal_conflict(problem):
    # robot 0 parks at (2, 0) at t=2; robot 1 passes through it at t=3
    b = [(3, 0), (3, 0), (3, 0), (2, 0), (2, 1), (3, 1), (3, 2)]
    assert "stay-at-goal" in kinds(problem, [GOOD[0], b])


def test_claimed_costs_are_recomputed(problem):
    assert kinds(problem, GOOD, [(2, 3), (2, 17)]) == {"cost"}
    assert kinds(problem, GOOD, [(2, 3)]) == {"cost"}
    with pytest.raises(InvalidPlan):
        check_plan(problem, GOOD, [(1, 3), (2, 18)])


def test_wrong_number_of_paths(problem):
    assert kinds(problem, GOOD[:1]) == {"count"}
