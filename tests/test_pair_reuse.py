"""Reused pairwise optima (planner.cbs.pairs, ``LcbsConfig.pairwise_reuse``).

Three checks: :func:`satisfies` never passes a path the low level's own constraint
semantics reject; every answer taken from an ancestor's entry equals a fresh sub-search's
on the same node (the guarantee itself, checked where it is used); and LCBS with the reuse
equals the brute-force oracle on forced-conflict and small crowded draws, with the share of
draws where a reused answer was used asserted, so that the oracle sees the new case.
"""

from __future__ import annotations

from dataclasses import replace

from hypothesis import event, given, settings
from hypothesis import strategies as st

from planner import MapfProblem
from planner.cbs.lex import LexSearch
from planner.cbs.lexconfig import LcbsConfig
from planner.cbs.node import CTNode
from planner.cbs.pairs import satisfies
from planner.constraints import AgentConstraints, Constraint, Kind
from tests.instances import conflict_instances, small_instances
from tests.oracle import assert_oracle_optimum

LIMIT = 120.0
REUSE = LcbsConfig(pairwise_reuse=True)  # the default; said here for the test
FRESH = replace(REUSE, pairwise_reuse=False)

SIZE = 6  # cells 0..5 of a path's world, times 0..5


@st.composite
def path_and_constraints(draw):
    """A path over cells 0..5 (moves unchecked: only the constraint semantics are tested)
    and 1-3 constraints of every kind except POSITIVE (compiled from a pin ball)."""
    path = tuple(draw(st.lists(st.integers(0, SIZE - 1), min_size=1, max_size=6)))
    cons = []
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from([Kind.VERTEX, Kind.EDGE, Kind.RANGE, Kind.LENGTH]))
        t, v, u = draw(st.integers(0, 6)), draw(st.integers(0, SIZE - 1)), draw(st.integers(0, 5))
        if kind is Kind.VERTEX and t == 0:
            t = 1  # the start is never constrained
        if kind is Kind.RANGE and t == 0:
            t = 1
        cons.append(Constraint(kind, 0, t, v, u if kind is Kind.EDGE else -1))
    return path, cons


@settings(max_examples=300, deadline=None)
@given(path_and_constraints())
def test_satisfies_only_paths_the_low_level_accepts(inst):
    path, cons = inst
    if not satisfies(path, cons):
        event("rejected")
        return
    event("accepted")
    ac = AgentConstraints.compile(cons, SIZE, path[-1])
    last = len(path) - 1
    for t in range(last):
        assert not ac.blocked(path[t], path[t + 1], t), (path, cons, t)
    assert ac.may_finish(path[-1], last), (path, cons)
    for t in range(last, ac.last_time + 1):  # parked at the goal for good
        assert not ac.blocked(path[-1], path[-1], t), (path, cons, t)


def test_satisfies_reads_a_pin_as_being_there():
    pin = [Constraint(Kind.POSITIVE, 0, 2, 4)]
    assert satisfies((1, 2, 4, 5), pin) and not satisfies((1, 2, 3, 4), pin)
    assert satisfies((1, 4), pin)  # parked at 4 from time 1 on


class Checked(LexSearch):
    """LCBS whose every reused pairwise answer is compared with a fresh sub-search."""

    used = 0

    def pair_increase(self, node: CTNode, a: int, b: int) -> int | None:
        before = self.pair_plans.reused
        key = (node.cids[min(a, b)], node.cids[max(a, b)])
        had = key in self.pair_cache
        value = super().pair_increase(node, a, b)
        if had or self.pair_plans.reused == before:
            return value
        self.used += 1
        fresh = LexSearch(self.problem, self.order.ranks, LIMIT, None, FRESH, env=self.env)
        assert fresh.pair_increase(node, a, b) == value, (a, b)
        return value


def solve(problem: MapfProblem, order, config: LcbsConfig) -> Checked:
    s = Checked(problem, order, LIMIT, None, config)
    assert_oracle_optimum(problem, order, s.run())
    return s


def _share(strategy, n: int) -> float:
    hits: list[bool] = []

    @settings(max_examples=n, deadline=None, database=None, derandomize=True)
    @given(strategy)
    def prop(inst):
        problem, order = inst
        hit = solve(problem, order, REUSE).used > 0
        event("a reused pairwise answer" if hit else "no reuse")
        hits.append(hit)

    prop()
    return sum(hits) / len(hits)


def test_pair_reuse_equals_bruteforce_on_forced_conflicts():
    share = _share(conflict_instances(), 50)  # 24 % when written
    assert share >= 0.15, f"only {share:.0%} of the draws reused a pairwise answer"


def test_pair_reuse_equals_bruteforce_on_small_crowds():
    # 2 of 30 when written; 0 of those 30 and 5 of 60 draws once sub-searches stopped on
    # their budget fall back to the single-objective budget (tiers.pairwise_budget)
    share = _share(small_instances(max_side=4, max_agents=4, min_objectives=2), 60)
    assert share > 0, "no draw reused a pairwise answer"
