"""ARVI and SAIA adapted to joint observations: same outputs as CIMOP, never a wrong context."""

from __future__ import annotations

import random

import pytest

from planner.arvi import ArviPolicy
from planner.builtin import load_builtin
from planner.costs import CostModel
from planner.executor import InferenceState, InferenceStatus, Limits, run_inference
from planner.problem import MapfProblem
from planner.saia import SaiaPolicy
from planner.validate import validate_plan

LIM = Limits(stage1_seconds=20, max_rounds=40, max_steps=600)


def _state(domain, n: int) -> InferenceState:
    starts, _ = domain.robots(n)
    return InferenceState(
        domain, domain.prior, starts, 0, (0,) * len(domain.landmarks), frozenset()
    )


@pytest.mark.parametrize("policy_cls", [ArviPolicy, SaiaPolicy])
@pytest.mark.parametrize("name", ["salp", "warehouse", "forestfire", "warehouse-hardware"])
def test_baselines_never_wrong_and_consistent(policy_cls, name: str) -> None:
    d = load_builtin(name)
    n = min(10, d.max_robots)
    starts, _ = d.robots(n)
    for seed, ctx in enumerate(d.context_names):
        res = run_inference(d, policy_cls(d, n), ctx, starts, seed=seed, limits=LIM)
        assert res.status in (InferenceStatus.COLLAPSED, InferenceStatus.UNDETERMINED)
        assert res.belief.prob(ctx) > 0
        if res.status is InferenceStatus.COLLAPSED:
            assert res.inferred_context == ctx
        for o in res.observations:
            lm = d.landmarks[d.landmark_index(o.landmark)]
            assert set(lm.slots) <= {tr[o.time] for tr in res.trajectories}
            assert ctx in o.member
        p = MapfProblem(d.grid, CostModel.unit(d.grid), starts, [t[-1] for t in res.trajectories])
        assert validate_plan(p, res.trajectories) == []
        assert len(res.entropy_trace) == len(res.trajectories[0])


def test_baseline_targets_are_independent_slots() -> None:
    d = load_builtin("forestfire")
    st = _state(d, 10)
    for tg in (
        ArviPolicy(d, 10).targets(st, random.Random(0)),
        SaiaPolicy(d, 10).targets(st, random.Random(0)),
    ):
        assert tg is not None
        cells = list(tg.cells.values())
        assert len(set(cells)) == len(cells)
        slots = d.slot_cells()
        assert all(c in slots for c in cells)
        # no team logic: each robot gets at most one slot, robots are not grouped to k
        assert set(tg.cells) <= set(range(10))


def test_saia_is_seeded() -> None:
    d = load_builtin("warehouse")
    starts, _ = d.robots(5)
    a = run_inference(d, SaiaPolicy(d, 5), "congested", starts, seed=4, limits=LIM)
    b = run_inference(d, SaiaPolicy(d, 5), "congested", starts, seed=4, limits=LIM)
    assert a.trajectories == b.trajectories and a.entropy_trace == b.entropy_trace


def test_no_informative_landmark_left_means_no_targets() -> None:
    d = load_builtin("salp-hardware")
    st = _state(d, 5)
    collapsed = InferenceState(
        d, d.prior, st.positions, 0, st.attempts, frozenset(), frozenset({0, 1})
    )
    assert ArviPolicy(d, 5).targets(collapsed, random.Random(0)) is None
    assert SaiaPolicy(d, 5).targets(collapsed, random.Random(0)) is None
