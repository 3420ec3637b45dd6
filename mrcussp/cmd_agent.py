"""``mrcussp agent``: one simulated GTernal robot process, a zenoh client of the service."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from mrcussp.errors import UsageError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("agent", help="run one simulated robot (zenoh client of the service)")
    p.add_argument("--id", required=True, help="robot id, e.g. r3")
    p.add_argument("--mission", required=True, help="mission id")
    p.add_argument("--connect", default="tcp/127.0.0.1:7447", help="the service's zenoh hub")
    p.add_argument("--domain", default="salp-hardware", help="built-in domain or domain file")
    p.add_argument(
        "--index", type=int, default=None, help="domain robot index (default: digits of --id)"
    )
    p.add_argument("--start", default=None, help="start cell X,Y (default: the domain's)")
    world = p.add_mutually_exclusive_group(required=True)
    world.add_argument("--world", type=Path, help="world file: {true_context, seed, slip}")
    world.add_argument("--true-context", help="the true context of the simulated world")
    p.add_argument("--seed", type=int, default=0, help="motion-noise seed (with --true-context)")
    p.add_argument("--slip", type=float, default=None, help="slip probability (default: domain)")
    p.add_argument("--speed", type=float, default=4.0, help="cells per second")
    p.add_argument("--rate", type=float, default=10.0, help="pose messages per second")
    p.add_argument("--lease-ms", type=int, default=2000, help="zenoh lease announced (ms)")
    p.add_argument("--connect-timeout", type=float, default=30.0)
    p.add_argument("--stay", action="store_true", help="keep running after the mission ends")
    p.add_argument("--latency-log", type=Path, default=None, help="write receipt times here")
    p.add_argument("-v", "--verbose", action="store_true")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from planner.builtin import resolve_domain
    from robot_agent.agent import Agent, run_agent
    from robot_agent.world import World

    domain = resolve_domain(args.domain)
    if args.world is not None:
        world = World.from_file(domain, args.world)
        if args.slip is not None:
            world.slip = args.slip
    else:
        try:
            world = World(domain, args.true_context, args.seed, args.slip)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    if args.start is not None:
        try:
            x, y = (int(v) for v in args.start.split(","))
        except ValueError:
            raise UsageError(f"--start must be X,Y, got {args.start!r}") from None
        start = (x, y)
    else:
        idx = args.index
        if idx is None:
            m = re.search(r"(\d+)$", args.id)
            if m is None:
                raise UsageError(f"cannot derive a robot index from id {args.id!r}: use --index")
            idx = int(m.group(1))
        if not 0 <= idx < domain.max_robots:
            raise UsageError(f"robot index {idx} outside 0..{domain.max_robots - 1}")
        start = domain.starts[idx]
    if not (args.speed > 0 and args.rate > 0):
        raise UsageError("--speed and --rate must be positive")
    agent = Agent(
        robot=args.id,
        mission=args.mission,
        connect=args.connect,
        domain=domain,
        world=world,
        start=start,
        speed=args.speed,
        rate=args.rate,
        lease_ms=args.lease_ms,
        connect_timeout=args.connect_timeout,
        exit_on_end=not args.stay,
        latency_log=args.latency_log,
        verbose=args.verbose,
    )
    return run_agent(agent)
