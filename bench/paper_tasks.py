"""One run of each paper experiment (executed in a sweep worker process, :mod:`bench.sweep`).

Instances: instance ``i`` of a paper domain is :func:`planner.instances.generate` with
seed ``i`` (its own landmarks, map or fire, and randomised starts), its first ``n``
robots, true context ``contexts[i mod 3]``. The hardware variants (Fig. 6) are the
built-in ``salp-hardware`` and ``warehouse-hardware``.

Stage-2 methods: ``lcbs`` (this project's LCBS, every improvement on, as the pipeline runs
it), ``lcbs-plain`` (the paper's Algorithm 4 with LA*, see :func:`plain_config`),
``lcbs-no-<knob>`` (ablation: one improvement off), ``bbmocbs-1``, ``mocbs``,
``scalarized``.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

#: LcbsConfig switches the ablation turns off one at a time
KNOBS = ("heuristic", "pairwise", "bypass", "target_reasoning", "rectangle")


def instance(domain: str, robots: int, seed: int, redundant: int = 0) -> tuple[Any, str]:
    """Generated instance ``seed`` of ``domain``, first ``robots`` robots, its true context."""
    from planner.instances import generate, with_redundant

    dom = generate(domain, seed)
    if redundant:
        dom = with_redundant(dom, redundant, seed)
    starts, goals = dom.robots(robots)
    dom = dataclasses.replace(dom, starts=starts, goals=goals)
    return dom, dom.context_names[seed % len(dom.context_names)]


def redundant_count(domain: str, seed: int, pct: int) -> int:
    """Landmarks to add so that ``pct`` % of all landmarks are redundant copies."""
    from planner.instances import generate

    n = len(generate(domain, seed).landmarks)
    return round(n * pct / (100 - pct)) if pct < 100 else 0


def plain_config() -> Any:
    """The paper's plain LCBS (Algorithm 4 with LA*): the preset ``LcbsConfig.plain()``."""
    from planner.lcbs import LcbsConfig

    return LcbsConfig.plain()


def stage2_config(algorithm: str) -> Any:
    """The search config of ``algorithm`` (the pipeline's, except for the LCBS variants)."""
    from planner.executor import default_search_config

    if algorithm == "lcbs-plain":
        return plain_config()
    cfg = default_search_config()
    if algorithm.startswith("lcbs-no-"):
        knob = algorithm.removeprefix("lcbs-no-")
        if knob not in KNOBS:
            raise ValueError(f"unknown LCBS ablation {algorithm!r}")
        # mypy checks ** against every field's type; KNOBS are LcbsConfig's bool fields
        off: dict[str, Any] = {knob: False}
        cfg = dataclasses.replace(cfg, **off)
    return cfg


def solve_stage2(problem: Any, order: tuple[int, ...], algorithm: str, budget: float) -> dict:
    """One stage-2 planner on ``problem`` through the registry (:mod:`planner.algorithms`):
    its plan summary (validated) and seconds. ``lcbs-plain`` and ``lcbs-no-<knob>`` are LCBS
    with :func:`stage2_config`; BB-MO-CBS-k takes no order (it returns non-dominated plans).
    """
    from planner.algorithms import parse_stage2
    from planner.algorithms import solve_stage2 as run

    family = "lcbs" if algorithm.startswith("lcbs") else algorithm
    choice = parse_stage2(family)
    t0 = time.perf_counter()
    out = run(
        problem,
        choice,
        order if choice.info.takes_order else None,
        time_limit=budget,
        config=stage2_config(algorithm),
    )
    seconds = time.perf_counter() - t0
    if out.violations:
        raise RuntimeError(f"{algorithm}: plan failed validation: {out.violations[0].message}")
    res = out.result
    extra: dict[str, Any] = {
        "ct_nodes": res.stats.ct_expanded,
        "expansions": res.stats.low_level_expansions,
    }
    if out.scalar_m is not None:
        extra.update(scalar_m=out.scalar_m, m_check=out.m_check)
    if out.frontier_complete is not None:
        extra.update(frontier=[list(v) for v in out.frontier or ()], complete=out.frontier_complete)
    return {
        "seconds": seconds,
        "status": res.status.value,
        "reason": res.reason.value,
        "total": list(res.total),
        "valid": True if res.solved else None,
        **extra,
    }


def run_inference_task(
    domain: str,
    robots: int,
    seed: int,
    method: str,
    limit: float,
    step_cap: int,
    redundant_pct: int = 0,
) -> dict[str, Any]:
    """Stage 1 on instance ``seed``; a run that does not collapse is reported as such."""
    from planner.executor import Limits, run_inference
    from planner.pipeline import make_policy

    extra = redundant_count(domain, seed, redundant_pct) if redundant_pct else 0
    dom, ctx = instance(domain, robots, seed, extra)
    pol = make_policy(method, dom, robots)
    lim = Limits(stage1_seconds=limit, max_steps=step_cap)
    t0 = time.perf_counter()
    inf = run_inference(dom, pol, ctx, dom.starts, seed=seed, limits=lim)
    return {
        "seconds": time.perf_counter() - t0,
        "status": inf.status.value,
        "correct": inf.inferred_context == ctx,
        "landmarks": len(dom.landmarks),
        "redundant_landmarks": extra,
        "entropy_trace": list(inf.entropy_trace),
        "cumulative_entropy": inf.cumulative_entropy,
        "collapse_step": inf.collapse_step,
    }


def run_stage2_task(domain: str, robots: int, seed: int, algorithm: str, budget: float) -> dict:
    """Stage 2 of instance ``seed`` from its starts, under its true context's order."""
    from planner.problem import MapfProblem

    dom, ctx = instance(domain, robots, seed)
    order = dom.order_of(ctx).ranks
    problem = MapfProblem(dom.grid, dom.costs, dom.starts, dom.goals)
    return {"context": ctx, "order": list(order), **solve_stage2(problem, order, algorithm, budget)}


def run_salp35_task(algorithm: str, budget: float) -> dict:
    """Stage 2 of the built-in 35-robot salp domain (the authors' C++ comparison)."""
    from planner.builtin import load_builtin
    from planner.problem import MapfProblem

    dom = load_builtin("salp")
    ctx = dom.context_names[0]
    order = dom.order_of(ctx).ranks
    problem = MapfProblem(dom.grid, dom.costs, dom.starts, dom.goals)
    return {"context": ctx, **solve_stage2(problem, order, algorithm, budget)}


def run_pipeline_task(
    domain: str, context: str, stage1: str, stage2: str, limit: float
) -> dict[str, Any]:
    """Fig. 6: stage 1 then stage 2 on a built-in hardware variant (5 robots)."""
    from planner.builtin import load_builtin
    from planner.executor import Limits, run_inference
    from planner.pipeline import make_policy
    from planner.problem import MapfProblem

    dom = load_builtin(domain)
    starts, goals = dom.robots()
    t0 = time.perf_counter()
    inf = run_inference(
        dom, make_policy(stage1, dom, len(starts)), context, starts,
        limits=Limits(stage1_seconds=limit),
    )  # fmt: skip
    s1 = time.perf_counter() - t0
    out: dict[str, Any] = {"stage1_seconds": s1, "stage1_status": inf.status.value}
    if inf.status.value == "timeout":
        return {**out, "stage2_seconds": None, "status": "timeout", "total_seconds": None}
    here = tuple(tr[-1] for tr in inf.trajectories)
    now = dom.at_step(inf.steps)
    problem = MapfProblem(now.grid, now.costs, here, goals)
    order = dom.order_of(inf.inferred_context).ranks
    s2 = solve_stage2(problem, order, stage2, limit)
    return {
        **out,
        "inferred": inf.inferred_context,
        "stage2_seconds": s2["seconds"],
        "status": s2["status"],
        "total": s2["total"],
        "total_seconds": s1 + s2["seconds"],
    }
