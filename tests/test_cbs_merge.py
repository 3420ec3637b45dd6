"""Merging: a merge drops only the constraints between its members; LCBS stays optimal."""

from __future__ import annotations

from hypothesis import given, settings

from planner.cbs.node import without
from planner.constraints import Constraint, Kind
from planner.lcbs import LcbsConfig, lcbs
from tests.instances import small_instances
from tests.oracle import assert_oracle_optimum

LIMIT = 120.0


def _items(cl):
    out = []
    while cl is not None:
        out.append(cl[0])
        cl = cl[1]
    return out


def test_without_drops_exactly_the_constraints_against_members():
    c1 = Constraint(Kind.VERTEX, 0, 1, 5, other=1)
    c2 = Constraint(Kind.VERTEX, 0, 2, 6, other=2)
    c3 = Constraint(Kind.EDGE, 0, 3, 7, 8, other=1)
    cl = (c1, (c2, (c3, None)))
    kept = without(cl, {0, 1})
    assert _items(kept) == [c2]
    assert without(cl, {0, 3}) is cl  # nothing to drop: the same list, the same id


@settings(max_examples=30, deadline=None)
@given(small_instances(max_side=4))
def test_merging_at_every_conflict_equals_bruteforce_optimum(inst):
    # merge_threshold 1: every split pair is merged at once, so the joint searches run
    # with the members' mutual constraints dropped, on zero-cost plateaus as elsewhere
    problem, order = inst
    cfg = LcbsConfig(merge_threshold=1, tree_merge_threshold=1, pair_check_threshold=None)
    assert_oracle_optimum(problem, order, lcbs(problem, order, time_limit=LIMIT, config=cfg))
