"""``mrcussp agent``: one simulated GTernal robot process, a zenoh client of the service.

Every option but ``--stay``, ``--latency-log`` and ``-v`` also has an environment variable,
``MRCUSSP_AGENT_<OPTION>`` (e.g. ``MRCUSSP_AGENT_TRUE_CONTEXT`` for ``--true-context``; the
list is :data:`ENV_VARS`), read as its default, for containers (``docker/compose.yaml``); a
flag on the command line wins.
"""

from __future__ import annotations

import argparse
import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from mrcussp.errors import UsageError

#: option destination -> the environment variable that gives its default
ENV_VARS: dict[str, str] = {
    d: f"MRCUSSP_AGENT_{d.upper()}"
    for d in (
        "id",
        "mission",
        "connect",
        "domain",
        "index",
        "start",
        "world",
        "true_context",
        "seed",
        "slip",
        "speed",
        "dynamics",
        "rate",
        "lease_ms",
        "connect_timeout",
        "credentials",
        "tls_ca",
        "tls_cert",
        "tls_key",
    )
}


def _env(dest: str, default: str | None = None) -> str | None:
    """The default of option ``dest``: its environment variable, else ``default``."""
    return os.environ.get(ENV_VARS[dest]) or default


def _helps(dest: str, text: str) -> str:
    return f"{text} [env {ENV_VARS[dest]}]"


def _option(
    target: argparse._ActionsContainer,
    flag: str,
    text: str,
    default: str | None = None,
    needed: bool = False,
    type: Callable[[str], Any] = str,
) -> None:
    """Add ``flag`` with its ``MRCUSSP_AGENT_*`` default; ``needed``: required unless set."""
    dest = flag.lstrip("-").replace("-", "_")
    value = _env(dest, default)
    target.add_argument(
        flag,
        type=type,
        default=value,
        required=needed and value is None,
        help=_helps(dest, text),
    )


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("agent", help="run one simulated robot (zenoh client of the service)")
    # argparse converts a string default with the option's type, so the environment's
    # values are checked like flags (a bad one exits 2 naming the option)
    _option(p, "--id", "robot id, e.g. r3", needed=True)
    _option(p, "--mission", "mission id", needed=True)
    _option(p, "--connect", "the zenoh hub or router", "tcp/127.0.0.1:7447")
    _option(p, "--domain", "built-in domain or domain file", "salp-hardware")
    _option(p, "--index", "domain robot index (default: digits of --id)", type=int)
    _option(p, "--start", "start cell X,Y (default: the domain's)")
    world = p.add_mutually_exclusive_group(
        required=_env("world") is None and _env("true_context") is None
    )
    _option(world, "--world", "world file: {true_context, seed, slip, accuracy}", type=Path)
    _option(world, "--true-context", "the true context of the simulated world")
    _option(p, "--seed", "motion-noise seed (with --true-context)", "0", type=int)
    _option(p, "--slip", "slip probability (default: domain)", type=float)
    _option(p, "--speed", "cells per second", "4.0", type=float)
    _option(
        p, "--dynamics", "grid (cell to cell, default) or robotarium (GTernal unicycle)", "grid"
    )
    _option(p, "--rate", "pose messages per second", "10.0", type=float)
    _option(p, "--lease-ms", "zenoh lease announced (ms)", "2000", type=int)
    _option(p, "--connect-timeout", "seconds to retry reaching the hub", "30.0", type=float)
    _option(
        p,
        "--credentials",
        "the robot's hub login: a JSON file as POST /missions gives it per robot",
        type=Path,
    )
    _option(p, "--tls-ca", "mutual TLS: the CA certificate (PEM; with a tls/ endpoint)")
    _option(p, "--tls-cert", "mutual TLS: this robot's certificate (PEM)")
    _option(p, "--tls-key", "mutual TLS: this robot's private key (PEM)")
    p.add_argument("--stay", action="store_true", help="keep running after the mission ends")
    p.add_argument("--latency-log", type=Path, default=None, help="write receipt times here")
    p.add_argument("-v", "--verbose", action="store_true")
    p.set_defaults(func=run)


def _endpoint(text: str) -> str:
    proto, sep, rest = text.partition("/")
    host, colon, port = rest.rpartition(":")
    if not sep or proto not in ("tcp", "tls") or not colon or not host or not port.isdigit():
        raise UsageError(
            f"--connect must be tcp/HOST:PORT or tls/HOST:PORT (e.g. tcp/127.0.0.1:7447),"
            f" got {text!r}"
        )
    return text


def _credential(path: Path | None, mission: str, robot: str) -> Any:
    from pydantic import ValidationError

    from schemas.missions import ZenohCredential

    if path is None:
        return None
    try:
        cred = ZenohCredential.model_validate_json(path.read_bytes())
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "document"
        raise UsageError(f"--credentials {path}: {where}: {first['msg']}") from None
    if (cred.mission, cred.robot) != (mission, robot):
        raise UsageError(
            f"--credentials {path} are for {cred.mission}/{cred.robot}, not {mission}/{robot}"
        )
    return cred


def _tls(args: argparse.Namespace) -> Any:
    from schemas.missions import ZenohTls

    files = (args.tls_ca, args.tls_cert, args.tls_key)
    if not any(files):
        return None
    if not all(files):
        raise UsageError("--tls-ca, --tls-cert and --tls-key go together")
    for f in files:
        if not Path(f).is_file():
            raise UsageError(f"TLS file {f} not found")
    return ZenohTls(ca=args.tls_ca, cert=args.tls_cert, key=args.tls_key)


def run(args: argparse.Namespace) -> int:
    from planner.builtin import resolve_domain
    from robot_agent.agent import Agent, run_agent
    from robot_agent.session import HubUnreachable
    from robot_agent.world import World

    connect = _endpoint(args.connect)
    credential = _credential(args.credentials, args.mission, args.id)
    tls = _tls(args)
    if tls is not None and not connect.startswith("tls/"):
        raise UsageError(f"--tls-* needs a tls/HOST:PORT endpoint, got {connect!r}")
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
    if args.dynamics not in ("grid", "robotarium"):
        raise UsageError(f"--dynamics must be grid or robotarium, got {args.dynamics!r}")
    if args.dynamics == "robotarium":
        from robot_agent.dynamics import max_speed

        if args.speed > max_speed():
            raise UsageError(
                f"--speed {args.speed}: a GTernal keeps up at most {max_speed():.2f} cells/s"
            )
    agent = Agent(
        robot=args.id,
        mission=args.mission,
        connect=connect,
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
        dynamics=args.dynamics,
        credential=credential,
        tls=tls,
    )
    try:
        return run_agent(agent)
    except HubUnreachable as exc:
        login = "" if credential is None else f" as {credential.user}"
        raise UsageError(f"cannot open a session with the hub at {connect}{login}: {exc}") from None
