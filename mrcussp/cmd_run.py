"""``mrcussp run``: the two-stage pipeline (stage 1 inference, stage 2 LCBS) on a domain."""

from __future__ import annotations

import argparse
import json
import sys


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="infer the context (CIMOP/ARVI/SAIA), then plan to the goals with LCBS",
    )
    p.add_argument(
        "domain",
        metavar="DOMAIN",
        help="built-in (salp, warehouse, forestfire, salp-hardware, warehouse-hardware)"
        " or a domain file (.json)",
    )
    p.add_argument(
        "--stage1", default="cimop", help="stage-1 algorithm: cimop (default), arvi or saia"
    )
    p.add_argument(
        "--stage2",
        default="lcbs",
        help="stage-2 planner: lcbs (default) or another that takes an order"
        " (cbs, scalarized, anytime, mocbs)",
    )
    p.add_argument("--true-context", required=True, help="the context the world is in")
    p.add_argument("--robots", type=int, default=None, help="use the first N robots")
    p.add_argument("--seed", type=int, default=0, help="seed of the simulation (default 0)")
    p.add_argument("--slip", type=float, default=None, help="slip probability of a move")
    p.add_argument(
        "-t", "--time-limit", type=float, default=60.0, help="seconds per stage (default 60)"
    )
    p.add_argument(
        "--accuracy",
        type=float,
        default=None,
        help="noisy landmarks: each robot reads the true member with this probability"
        " (default: the domain's own models, noise-free for the built-ins)",
    )
    p.add_argument(
        "--delta",
        type=float,
        default=0.01,
        help="noisy landmarks: stage 1 decides once a context reaches 1 - delta (default 0.01)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from mrcussp.errors import EXIT_INTERNAL, EXIT_NO_PLAN, EXIT_OK, EXIT_UNDETERMINED, UsageError
    from planner.algorithms import parse_stage1
    from planner.builtin import resolve_domain
    from planner.executor import Limits, RunStatus, executable_stage2
    from planner.pipeline import run_pipeline
    from planner.validate import validate_plan

    stage1 = parse_stage1(args.stage1)
    stage2 = executable_stage2(args.stage2)
    if args.robots is not None and args.robots < 1:
        raise UsageError(f"--robots must be at least 1, got {args.robots}")
    if args.slip is not None and not (0.0 <= args.slip < 1.0):
        raise UsageError(f"--slip must be in [0, 1), got {args.slip}")
    if args.accuracy is not None and not (0.0 < args.accuracy <= 1.0):
        raise UsageError(f"--accuracy must be in (0, 1], got {args.accuracy}")
    if not (0.0 <= args.delta < 1.0):
        raise UsageError(f"--delta must be in [0, 1), got {args.delta}")
    if not args.time_limit > 0:
        raise UsageError(f"--time-limit must be positive, got {args.time_limit}")
    domain = resolve_domain(args.domain)
    if args.true_context not in domain.context_names:
        raise UsageError(
            f"--true-context {args.true_context!r} is not a context of {domain.name}"
            f" ({', '.join(domain.context_names)})"
        )
    if args.robots is not None and args.robots > domain.max_robots:
        raise UsageError(f"--robots {args.robots}: {domain.name} defines {domain.max_robots}")
    domain = domain.with_accuracy(args.accuracy)
    limits = Limits(
        stage1_seconds=args.time_limit, stage2_seconds=args.time_limit, delta=args.delta
    )
    res = run_pipeline(
        domain,
        args.true_context,
        stage1=stage1,
        stage2=stage2,
        robots=args.robots,
        seed=args.seed,
        slip=args.slip,
        limits=limits,
    )
    nav = res.navigation
    if res.slip == 0.0 and nav is not None and nav.first_plan is not None:
        plan = nav.first_plan
        if plan.solved and res.stage2_problem is not None:
            bad = validate_plan(res.stage2_problem, plan.paths, plan.costs)
            if bad:  # never expected: the planner and the validator are independent
                print(
                    f"mrcussp: internal error: stage-2 plan failed validation: {bad[0].message}",
                    file=sys.stderr,
                )
                return EXIT_INTERNAL
    if args.json:
        print(json.dumps(res.to_json()))
    else:
        inf = res.inference
        print(
            f"status: {res.status.value}; domain {res.domain}; stage 1 {res.stage1};"
            f" stage 2 {res.stage2};"
            f" robots {len(res.trajectories)}; seed {res.seed}; slip {res.slip}"
        )
        print(
            f"true context: {res.true_context}; inferred: {res.inferred_context}"
            f" ({inf.status.value}); order: {' > '.join(res.order)}"
        )
        if res.domain_noisy:
            collapse = (
                f"decided at step {inf.steps} with P(error) {inf.error_probability:.2g}"
                if inf.status.value == "decided"
                else f"no decision (P(error) {inf.error_probability:.2g})"
            )
        else:
            collapse = (
                "belief did not collapse"
                if inf.collapse_step is None
                else f"belief collapsed at step {inf.collapse_step}"
            )
        print(
            f"{collapse}; cumulative entropy {inf.cumulative_entropy}"
            + (f" ({sum(inf.shannon_trace):.1f} bits)" if res.domain_noisy else "")
            + "; observations: "
            + (", ".join(f"{o.landmark}@t{o.time}" for o in inf.observations) or "none")
        )
        print(f"stage seconds: stage1 {res.stage1_seconds:.3f}, stage2 {res.stage2_seconds:.3f}")
        if res.total:
            print(
                "total: "
                + ", ".join(f"{n}={v}" for n, v in zip(res.objectives, res.total, strict=True))
            )
    if res.status is RunStatus.SOLVED:
        return EXIT_OK
    return EXIT_UNDETERMINED if res.status is RunStatus.UNDETERMINED else EXIT_NO_PLAN
