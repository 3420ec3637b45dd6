"""Belief update (paper Eq. 1) and entropy on hand-checked cases."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.belief import (
    Belief,
    entropy,
    entropy_reduction,
    expected_entropy_after,
    observe,
    update,
)
from planner.errors import InvalidProblem

ABC = ("a", "b", "c")


def test_uniform_entropy_is_support_minus_one() -> None:
    assert entropy(Belief.uniform(ABC)) == 2
    assert entropy(Belief(ABC, (0.0, 0.3, 0.7))) == 1
    assert entropy(Belief(ABC, (0.0, 0.0, 1.0))) == 0


def test_update_restricts_and_renormalises() -> None:
    b = Belief(ABC, (0.2, 0.3, 0.5))
    b2 = update(b, {"b", "c"})
    assert b2.probs == pytest.approx((0.0, 0.375, 0.625))
    assert entropy(b2) == 1
    b3 = update(b2, {"a", "c"})
    assert b3.probs == pytest.approx((0.0, 0.0, 1.0))
    assert b3.collapsed and b3.most_likely() == "c"


def test_update_to_empty_belief_raises() -> None:
    b = update(Belief.uniform(ABC), {"a"})
    with pytest.raises(InvalidProblem, match="probability 0"):
        update(b, {"b", "c"})
    with pytest.raises(InvalidProblem, match="unknown"):
        update(b, {"zzz"})


def test_observe_first_member_containing_truth() -> None:
    cover = (frozenset({"a", "b"}), frozenset({"b", "c"}))
    assert observe(cover, "b") == frozenset({"a", "b"})
    assert observe(cover, "c") == frozenset({"b", "c"})
    with pytest.raises(InvalidProblem):
        observe((frozenset({"a"}),), "c")


def test_expected_entropy_reduction_by_hand() -> None:
    b = Belief.uniform(ABC)
    full = tuple(frozenset({c}) for c in ABC)
    assert entropy_reduction(b, full) == pytest.approx(2.0)
    single = (frozenset({"a"}), frozenset({"b", "c"}))
    # 1/3 -> H 0, 2/3 -> H 1
    assert expected_entropy_after(b, single) == pytest.approx(2 / 3)
    assert entropy_reduction(b, single) == pytest.approx(4 / 3)
    assert entropy_reduction(b, (frozenset(ABC),)) == 0.0


def test_bad_beliefs_rejected() -> None:
    with pytest.raises(InvalidProblem):
        Belief(ABC, (0.0, 0.0, 0.0))
    with pytest.raises(InvalidProblem):
        Belief(ABC, (0.5, 0.5))
    with pytest.raises(InvalidProblem):
        Belief(("a", "a"), (0.5, 0.5))


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(0.01, 1.0), min_size=3, max_size=3),
    st.lists(st.sets(st.sampled_from(ABC), min_size=1), min_size=1, max_size=6),
    st.sampled_from(ABC),
)
def test_true_context_never_lost(
    weights: list[float], obs_sets: list[set[str]], truth: str
) -> None:
    b = Belief(ABC, tuple(weights))
    h = entropy(b)
    for s in obs_sets:
        members = (frozenset(s), frozenset(ABC) - frozenset(s) or frozenset(ABC))
        b = update(b, observe(members, truth))
        assert b.prob(truth) > 0
        assert entropy(b) <= h
        h = entropy(b)
        assert sum(b.probs) == pytest.approx(1.0)
