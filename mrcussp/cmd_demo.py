"""``mrcussp demo``: a live mission over zenoh on loopback, end to end.

Starts the service (the zenoh hub) and one ``mrcussp agent`` process per robot, posts the
mission, prints the belief as it evolves (from the server-sent events), then a summary
(steps to collapse, inferred context, per-robot costs), writes the replay (JSON) and a PNG
of the trajectories, and stops every process it started.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path
from typing import Any

from mrcussp.errors import UsageError

DEFAULT_CONTEXT = {
    "salp-hardware": "coral-sensitive",  # the paper's Fig. 5: cave 3 -> 2, crevice 2 -> 1
    "salp": "coral-sensitive",
    "warehouse": "congested",
    "warehouse-hardware": "congested",
    "forestfire": "dense-smoke",
}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="a live mission: service + agent processes over zenoh")
    p.add_argument(
        "--domain",
        default="salp-hardware",
        help="salp-hardware (default), warehouse, forestfire, or a domain file (.json)",
    )
    p.add_argument(
        "--robots", type=int, default=None, help="robots (default: 5, or the domain's count)"
    )
    p.add_argument("--true-context", default=None, help="the agents' world (default per domain)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--slip", type=float, default=None, help="slip probability (default: domain)")
    p.add_argument("--speed", type=float, default=5.0, help="cells per second")
    p.add_argument(
        "--accuracy",
        type=float,
        default=None,
        help="noisy sensing: each robot reads a landmark right with this probability",
    )
    p.add_argument("--delta", type=float, default=0.01, help="noisy: decide at 1 - delta")
    p.add_argument("--out", type=Path, default=Path("demo-output"), help="replay and PNG here")
    p.add_argument("--timeout", type=float, default=180.0, help="seconds for the whole mission")
    p.set_defaults(func=run)


def _fmt_belief(b: dict[str, float]) -> str:
    return "  ".join(f"{c}={p:.2f}" for c, p in b.items())


def _mission_domain(name_or_path: str, domain: Any) -> str | dict[str, Any]:
    """What ``POST /missions`` takes: a built-in's name, or a file's domain inline (its map
    and layers inline too: an inline domain may name no file)."""
    from planner.builtin import BUILTINS
    from planner.domain import domain_to_dict, map_text

    if name_or_path in BUILTINS:
        return name_or_path
    obj = domain_to_dict(domain, map_file="inline")
    obj["map"] = {"rows": map_text(domain.grid).split("\nmap\n", 1)[1].splitlines()}
    return {"inline": obj}


def run(args: argparse.Namespace) -> int:
    from planner.builtin import resolve_domain
    from robot_agent.launch import Fleet

    domain = resolve_domain(args.domain)
    ctx = args.true_context or DEFAULT_CONTEXT.get(domain.name, domain.context_names[0])
    if ctx not in domain.context_names:
        raise UsageError(f"unknown context {ctx!r}; {args.domain} has {domain.context_names}")
    if args.robots is None:
        args.robots = min(5, domain.max_robots)
    if not 1 <= args.robots <= domain.max_robots:
        raise UsageError(f"--robots must be 1..{domain.max_robots} for {domain.name}")
    args.out.mkdir(parents=True, exist_ok=True)
    mission = f"demo-{int(time.time())}"
    ids = [f"r{i}" for i in range(args.robots)]
    work = Path(tempfile.mkdtemp(prefix="mrcussp-demo-"))
    fleet = Fleet(work)
    print(f"demo: {domain.name}, {args.robots} robots, world context {ctx!r} (agents only)")
    print(f"demo: service {fleet.url}, zenoh hub {fleet.endpoint}, logs in {work}")
    print(f"demo: dashboard {fleet.url}/ (token in {work / 'tokens.txt'})")
    code = 1
    try:
        fleet.start_service()
        fleet.request(  # first: it issues the robots' hub credentials
            "POST",
            "/missions",
            {
                "id": mission,
                "domain": _mission_domain(args.domain, domain),
                "robots": ids,
                "true_context": ctx,
                **({} if args.accuracy is None else {"accuracy": args.accuracy}),
                "delta": args.delta,
            },
        )
        for r in ids:
            fleet.start_agent(
                r, mission, args.domain, ctx, seed=args.seed, speed=args.speed, slip=args.slip
            )
        deadline = time.monotonic() + args.timeout
        print(f"\nstep  belief ({', '.join(domain.context_names)})")
        prior = dict(zip(domain.context_names, domain.prior.probs, strict=True))
        print(f"{0:4d}  {_fmt_belief(prior)}")
        for kind, data in fleet.events(mission, timeout=max(5.0, args.timeout)):
            _print_event(kind, data)
            if time.monotonic() > deadline:
                print("demo: timeout; cancelling the mission")
                fleet.request("DELETE", f"/missions/{mission}")
                break
        info = fleet.request("GET", f"/missions/{mission}")
        replay = fleet.request("GET", f"/missions/{mission}/replay")
        code = _summary(info, replay, domain, args.out, mission)
        fleet.wait_agents(10.0)  # they exit on the mission's final status
    finally:
        fleet.close()
    print("demo: every process stopped")
    return code


def _print_event(kind: str, d: dict[str, Any]) -> None:
    if kind == "plan":
        teams = ", ".join(f"{t['landmark']} <- {'+'.join(t['robots'])}" for t in d["teams"])
        print(
            f"{d['start_step']:4d}  plan {d['plan_id']} ({d['phase']}, {d['horizon']} steps)"
            + (f": {teams}" if teams else ": LCBS to the goals")
        )
    elif kind == "observation":
        team = "+".join(d["robots"])
        print(f"{d['step']:4d}  {d['landmark']} sensed by {team}: {d['observation']}")
        off = {r: v for r, v in (d.get("readings") or {}).items() if v != d["observation"]}
        if off:
            print(f"      misread (evidence all the same): {json.dumps(off)}")
    elif kind == "belief":
        bits = d.get("shannon_entropy")
        more = "" if bits is None else f" ({bits:.2f} bits)"
        print(f"{d['step']:4d}  {_fmt_belief(d['belief'])}   H={d['entropy']}{more}")
    elif kind == "collapsed":
        print(f"{d['step']:4d}  belief collapsed: {d['context']} (order {' > '.join(d['order'])})")
    elif kind == "decided":
        print(
            f"{d['step']:4d}  decided: {d['context']} after {d['observations']} team readings,"
            f" error probability {d['error_probability']:.4f} (order {' > '.join(d['order'])})"
        )
    elif kind in ("robot_lost", "robot_readmitted", "deviation", "sense_skipped", "undetermined"):
        print(f"{d.get('step', 0):4d}  {kind}: {json.dumps(d)}")
    elif kind == "status":
        why = f" ({d['detail']})" if d["detail"] else ""
        print(f"{d['step']:4d}  mission {d['status']}{why}")


def _summary(
    info: dict[str, Any], replay: dict[str, Any], domain: Any, out: Path, mission: str
) -> int:
    from robot_agent.plot import plot_replay

    print("\nsummary")
    why = f" ({info['detail']})" if info["detail"] else ""
    print(f"  status:            {info['status']}{why}")
    step, ctx = info["collapse_step"], info["inferred_context"]  # None: not (yet) collapsed
    if info.get("accuracy") is None:
        print(f"  steps to collapse: {'did not collapse' if step is None else step}")
    else:  # noisy: stage 1 stops at 1 - delta
        print(f"  steps to decision: {'undecided' if step is None else step}")
        print(f"  error probability: {info['error_probability']:.4f} (delta {info['delta']})")
    print(f"  inferred context:  {ctx or 'none'} (true: {info['true_context'] or 'not given'})")
    if info["order"]:
        print(f"  order:             {' > '.join(info['order'])}")
    print(f"  total steps:       {info['step']}, replans {info['replans']}")
    print(f"  per-robot stage-2 costs ({', '.join(info['objectives'])}):")
    for r in info["robots"]:
        c = info["costs"].get(r["id"])
        at = "at goal" if r["cell"] == r["goal"] else f"at {r['cell']}, goal {r['goal']}"
        print(f"    {r['id']}: {c if c is not None else '-'}  ({at})")
    bad = _validate(domain, info, replay)
    print("  validator: " + ("ok" if not bad else bad))
    rp = out / f"{mission}.replay.json"
    rp.write_text(json.dumps(replay, indent=1))
    png = plot_replay(domain, replay, out / f"{mission}.png")
    print(f"  replay: {rp}\n  trajectories: {png}")
    ok = info["status"] == "completed" and info["inferred_context"] == info["true_context"]
    return 0 if ok and not bad else 1


def _validate(domain: Any, info: dict[str, Any], replay: dict[str, Any]) -> str:
    """Check the executed stage-2 trajectories with the planner's independent validator."""
    from planner import MapfProblem, validate_plan

    live = [r for r in info["robots"] if r["alive"]]
    if info["status"] != "completed" or not live:
        return f"not checked (mission {info['status']})"
    paths = []
    for r in live:
        traj = replay["trajectories"][r["id"]]
        paths.append([tuple(c) for c in traj[replay["stage2_start"].get(r["id"], 0) :]])
    horizon = max(len(p) for p in paths)
    paths = [p + [p[-1]] * (horizon - len(p)) for p in paths]
    problem = MapfProblem(
        domain.grid,
        domain.costs,
        tuple(p[0] for p in paths),
        tuple(tuple(r["goal"]) for r in live),
    )
    bad = validate_plan(problem, paths)
    return "" if not bad else f"{len(bad)} violations, first: {bad[0].message}"
