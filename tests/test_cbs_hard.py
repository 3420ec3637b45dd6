"""Small instances LCBS could not finish: three robots that must get past each other.

Drawn by ``conflict_instances`` in ``tests/test_relaxed.py`` (a corridor with one bay and a
third robot parked in the middle; shrunk by hypothesis). Robots 0 and 1 swap the ends of
a 3-cell corridor whose middle holds robot 2, with one bay above the middle. With one
free cell on a star no two robots can ever pass, so there is no plan; but every *pair*
alone has one, so the pairwise check cannot prove it, and the leading objective is
positive, so only the whole-tree merges (at 16,384 splits per pair, 1024 in ``plain()``)
could. With the default configuration's lazy evaluation and pairwise bounds, 100,000
low-level expansions ran out first (2597 CT nodes, no merge). The team check
(``LcbsConfig.team_check_threshold``) plans all robots jointly once the tree has grown on a
problem this small.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings

from planner import CostModel, Grid, MapfProblem, Objective, Status, lcbs
from planner.lcbs import ConflictRank, LcbsConfig
from tests.instances import conflict_instances
from tests.oracle import assert_oracle_optimum

BUDGET = 20_000
CONFIGS = {
    "relaxed": LcbsConfig(conflict_rank=ConflictRank.RELAXED),
    "default": LcbsConfig(),
    "exact": LcbsConfig(conflict_rank=ConflictRank.EXACT),
    # the paper's plain LCBS has no team check; with it (see the corridor's numbers)
    "plain+team": replace(LcbsConfig.plain(), team_check_threshold=64),
}


def star(second_bay: bool = False) -> MapfProblem:
    rows = ["@.@", "...", "@.@" if second_bay else "@@@"]
    grid = Grid.from_strings(rows)
    ones, zeros = np.ones((3, 3)), np.zeros((3, 3))
    cm = CostModel(grid, (Objective("o0", ones), Objective("o1", zeros)))
    return MapfProblem(grid, cm, ((0, 1), (2, 1), (1, 1)), ((2, 1), (0, 1), (1, 1)))


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_three_robots_on_a_star_are_proved_unsolvable_within_a_small_budget(name):
    p = star()
    assert p.grid.passable.tolist() == [
        [False, True, False],
        [True, True, True],
        [False, False, False],
    ]
    res = lcbs(p, (0, 1), max_expansions=BUDGET, config=CONFIGS[name])
    assert res.status is Status.INFEASIBLE, res.stats
    assert res.stats.merges >= 1
    assert_oracle_optimum(p, (0, 1), res)


def test_without_the_team_check_the_star_runs_out_of_budget():
    # the cause: no pair is unsolvable alone and positive costs defer merging
    cfg = replace(LcbsConfig(), team_check_threshold=None)
    res = lcbs(star(), (0, 1), max_expansions=BUDGET, config=cfg)
    assert res.status is Status.TIMEOUT
    assert res.stats.merges == 0


@pytest.mark.parametrize("name", sorted(CONFIGS))
@pytest.mark.parametrize("order", [(0, 1), (1, 0)])
def test_with_a_second_bay_the_star_solves_at_the_oracle_optimum(name, order):
    p = star(second_bay=True)
    res = lcbs(p, order, max_expansions=BUDGET, config=CONFIGS[name])
    assert res.status is Status.OPTIMAL, res.stats
    assert res.total == tuple(sum(c[i] for c in res.costs) for i in range(len(res.total)))
    assert_oracle_optimum(p, order, res)


@pytest.mark.parametrize("name", sorted(CONFIGS))
@pytest.mark.parametrize("order", [(0, 1), (1, 0)])
def test_the_team_check_itself_returns_the_oracle_optimum(name, order):
    # threshold 1: the first split plans every robot jointly, so the result is the team's
    cfg = replace(CONFIGS[name], team_check_threshold=1)
    p = star(second_bay=True)
    res = lcbs(p, order, max_expansions=BUDGET, config=cfg)
    assert res.stats.merges == 1, res.stats
    assert_oracle_optimum(p, order, res)


@settings(max_examples=60, deadline=None)
@given(conflict_instances())
def test_the_team_check_on_conflict_forcing_draws_equals_the_oracle(inst):
    problem, order = inst
    cfg = LcbsConfig(conflict_rank=ConflictRank.RELAXED, team_check_threshold=1)
    res = lcbs(problem, order, max_expansions=BUDGET, config=cfg)
    assert_oracle_optimum(problem, order, res)


def corridor() -> MapfProblem:
    """The draw of issue #14: robots 0 and 1 swap a 6-cell corridor's ends past robot 2.

    Two bays, above cells 0 and 3; the leading objective (o1) costs 1 everywhere. Before
    the team check LCBS (RELAXED) ran out of 400,000 expansions here (5387 CT nodes, 80
    merges; the default config 8094 and 349): the tree below the optimum is finite but
    large, and the whole-tree merges at 1024 splits per pair came late, then re-merged on
    every branch.
    """
    grid = Grid.from_strings([".@@.@@", "......", "@@@@@@"])
    layers = (
        [[0, 0, 1, 2, 0, 0], [1, 1, 1, 0, 1, 3], [2, 2, 0, 0, 1, 2]],
        [[1] * 6] * 3,
        [[3, 1, 3, 0, 1, 3], [3, 0, 1, 2, 1, 0], [3, 1, 2, 2, 1, 0]],
    )
    objs = tuple(Objective(f"o{i}", np.array(v, dtype=float)) for i, v in enumerate(layers))
    cm = CostModel(grid, objs)
    return MapfProblem(grid, cm, ((0, 1), (5, 1), (1, 1)), ((5, 1), (0, 1), (1, 1)))


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_the_issue_14_corridor_solves_at_the_oracle_optimum_within_a_small_budget(name):
    p, order = corridor(), (1, 0, 2)
    res = lcbs(p, order, max_expansions=2 * BUDGET, config=CONFIGS[name])
    assert res.status is Status.OPTIMAL, res.stats
    assert res.total == (27, 27, 27)
    assert_oracle_optimum(p, order, res)
