"""Two-stage pipeline (stage 1 then LCBS) and the ``mrcussp run`` command."""

from __future__ import annotations

import json

import pytest

from mrcussp.cli import main
from planner.builtin import builtin_names, load_builtin
from planner.costs import CostModel
from planner.errors import InvalidProblem
from planner.executor import InferenceStatus, Limits, RunStatus
from planner.pipeline import Stage1Kind, run_pipeline
from planner.problem import MapfProblem
from planner.result import Status
from planner.validate import validate_plan

CASES = [(name, ctx) for name in builtin_names() for ctx in load_builtin(name).context_names]
LIM = Limits(stage1_seconds=30, stage2_seconds=30)


@pytest.mark.parametrize(("name", "ctx"), CASES)
def test_two_stage_plan_validates(name: str, ctx: str) -> None:
    d = load_builtin(name)
    res = run_pipeline(d, ctx, robots=5, seed=1, limits=LIM)
    assert res.status is RunStatus.SOLVED
    assert res.inferred_context == ctx and res.order == d.order_names(ctx)
    nav = res.navigation
    assert nav is not None and nav.first_plan is not None and nav.replans == 0
    plan = nav.first_plan
    assert plan.status is Status.OPTIMAL
    assert plan.order == d.order_of(ctx).ranks
    assert res.stage2_problem is not None
    assert validate_plan(res.stage2_problem, plan.paths, plan.costs) == []
    # stage 2 starts where stage 1 ended, and the reported total is the plan's
    assert res.stage2_problem.starts == tuple(tr[-1] for tr in res.inference.trajectories)
    assert res.total == plan.total
    # executed trajectories over both stages: collision-free, from the starts to the goals
    starts, goals = d.robots(5)
    whole = MapfProblem(d.grid, CostModel.unit(d.grid), starts, goals)
    assert validate_plan(whole, res.trajectories) == []
    t1 = len(res.inference.trajectories[0]) - 1
    for r, tr in enumerate(res.trajectories):
        assert tr[: t1 + 1] == res.inference.trajectories[r]


def test_ten_robots_each_domain() -> None:
    for name in ("salp", "warehouse", "forestfire"):
        d = load_builtin(name)
        ctx = d.context_names[0]
        res = run_pipeline(d, ctx, robots=10, limits=LIM)
        assert res.status is RunStatus.SOLVED, (name, res.status)
        assert res.stage2_problem is not None and res.navigation is not None
        plan = res.navigation.first_plan
        assert plan is not None
        assert validate_plan(res.stage2_problem, plan.paths, plan.costs) == []


def test_stage2_uses_the_inferred_order() -> None:
    """Stage 2's total is lexicographically no worse under the inferred order than the plan
    under any other context's order, on the same stage-2 problem."""
    from planner.lcbs import lcbs

    d = load_builtin("warehouse")
    differs = False
    for ctx in d.context_names:
        res = run_pipeline(d, ctx, robots=5, limits=LIM)
        assert res.stage2_problem is not None
        mine = d.order_of(ctx)
        for other in d.context_names:
            alt = lcbs(res.stage2_problem, d.order_of(other).ranks, time_limit=30)
            assert alt.solved
            assert mine.key(res.total) <= mine.key(alt.total)
            differs = differs or alt.total != res.total
    assert differs  # the orders really lead to different plans on these instances


@pytest.mark.parametrize("kind", [k.value for k in Stage1Kind])
def test_all_stage1_methods_same_outputs(kind: str) -> None:
    d = load_builtin("warehouse-hardware")
    res = run_pipeline(d, "congested", stage1=kind, robots=5, seed=3, limits=LIM)
    assert res.stage1 == kind
    if res.inference.status is InferenceStatus.COLLAPSED:
        assert res.inferred_context == "congested"
    out = res.to_json()
    for key in (
        "status",
        "inferred_context",
        "order",
        "entropy_trace",
        "cumulative_entropy",
        "stage_seconds",
        "total",
        "trajectories",
    ):
        assert key in out
    assert set(out["stage_seconds"]) == {"stage1", "stage2"}
    json.dumps(out)


def test_bad_input() -> None:
    d = load_builtin("salp")
    with pytest.raises(InvalidProblem, match="unknown context"):
        run_pipeline(d, "sunny", robots=5)
    with pytest.raises(InvalidProblem, match="stage-?1"):
        run_pipeline(d, "nominal", stage1="oracle", robots=5)
    with pytest.raises(InvalidProblem, match="36"):
        run_pipeline(d, "nominal", robots=36)
    with pytest.raises(InvalidProblem, match="slip"):
        run_pipeline(d, "nominal", robots=5, slip=1.0)


def test_cli_run_json(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(
        ["run", "salp", "--stage1", "cimop", "--true-context", "nominal", "--robots", "5"]
        + ["--seed", "2", "--json"]
    )
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    assert out["status"] == "solved"
    assert out["inferred_context"] == "nominal"
    assert out["order"] == ["time", "energy", "coral"]
    assert out["entropy_trace"][0] == 2 and out["entropy_trace"][-1] == 0
    assert out["cumulative_entropy"] == sum(out["entropy_trace"])
    assert len(out["total"]) == 3 and len(out["trajectories"]) == 5
    assert all(len(p) == len(out["trajectories"][0]) for p in out["trajectories"])
    assert all(len(c) == 2 for c in out["trajectories"][0])


def test_cli_run_text_and_errors(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "salp-hardware", "--true-context", "coral-sensitive"]) == 0
    assert "inferred: coral-sensitive" in capsys.readouterr().out
    bad = [
        ["run", "salp", "--true-context", "sunny"],
        ["run", "salp", "--true-context", "nominal", "--stage1", "magic"],
        ["run", "salp", "--true-context", "nominal", "--robots", "0"],
        ["run", "salp", "--true-context", "nominal", "--robots", "99"],
        ["run", "salp", "--true-context", "nominal", "--slip", "2"],
        ["run", "no-such-domain", "--true-context", "nominal"],
        ["run", "/nonexistent/domain.json", "--true-context", "nominal"],
        ["run", "salp", "--true-context", "nominal", "--stage2", "magic"],
        ["run", "salp", "--true-context", "nominal", "--stage2", "bbmocbs-2"],  # a Pareto set
    ]
    for argv in bad:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.startswith("mrcussp: error: ") and err.count("\n") == 1, err


def test_stage2_plans_on_the_fire_as_it_stands_when_stage1_ends() -> None:
    d = load_builtin("forestfire")
    res = run_pipeline(d, "dense-smoke", robots=5, seed=0, limits=LIM)
    assert res.status is RunStatus.SOLVED and res.stage2_problem is not None
    t = res.inference.steps
    assert d.fire is not None and t >= d.fire.spread_every  # the fire has spread
    assert d.fire.burning(d.grid, t) > d.fire.burning(d.grid, 0)
    now = d.at_step(t).costs
    for used, want in zip(res.stage2_problem.costs.objectives, now.objectives, strict=True):
        assert used.layer.tolist() == want.layer.tolist()
    assert res.stage2_problem.costs.objectives[1].layer.tolist() != (
        d.costs.objectives[1].layer.tolist()
    )


@pytest.mark.parametrize("stage2", ["anytime", "cbs", "scalarized"])
def test_run_executes_any_stage2_planner_that_takes_an_order(stage2: str) -> None:
    # the same stage 1, then the chosen registry planner; its plan validates and the
    # executed total is recomputed from the trajectories, never taken from the planner
    d = load_builtin("salp")
    lcbs = run_pipeline(d, "coral-sensitive", robots=5, seed=1, limits=LIM)
    res = run_pipeline(d, "coral-sensitive", robots=5, seed=1, limits=LIM, stage2=stage2)
    assert res.status is RunStatus.SOLVED and res.stage2 == stage2
    assert res.inference.trajectories == lcbs.inference.trajectories
    nav = res.navigation
    assert nav is not None and nav.first_plan is not None and res.stage2_problem is not None
    assert nav.first_plan.algorithm.startswith(stage2[:3])
    if stage2 != "cbs":  # cbs plans the leading objective alone: its costs are that problem's
        plan = nav.first_plan
        assert validate_plan(res.stage2_problem, plan.paths, plan.costs) == []
    # lexicographic planners cannot beat LCBS's optimum under the inferred order
    rank = d.order_of("coral-sensitive").ranks
    assert [res.total[i] for i in rank] >= [lcbs.total[i] for i in rank]
    assert res.to_json()["stage2"] == stage2


def test_bbmocbs_is_refused_as_a_stage2_to_execute() -> None:
    with pytest.raises(InvalidProblem, match="Pareto set"):
        run_pipeline(load_builtin("salp"), "nominal", robots=3, limits=LIM, stage2="bbmocbs-2")
