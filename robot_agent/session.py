"""The agent's side of the hub: its zenoh client configuration (login, mutual TLS), the
open-with-retry of a client that may start before the hub, and the checks a plan must
pass before the agent follows it."""

from __future__ import annotations

import json
import threading
import time
from typing import Any

import zenoh

from planner.domain import Domain
from planner.grid import XY
from schemas.messages import PlanAssignment
from schemas.missions import ZenohCredential, ZenohTls


class HubUnreachable(Exception):
    """No session could be opened with the hub within the connect timeout."""


def client_config(
    connect: str,
    lease_ms: int = 2000,
    credential: ZenohCredential | None = None,
    tls: ZenohTls | None = None,
) -> zenoh.Config:
    """A zenoh client of the hub at ``connect``: no scouting, a short lease (hangs show);
    logged in with ``credential``, over mutual TLS with ``tls``."""
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("client"))
    conf.insert_json5("connect/endpoints", json.dumps([connect]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("transport/link/tx/lease", str(int(lease_ms)))
    if credential is not None:
        login = {"user": credential.user, "password": credential.password}
        conf.insert_json5("transport/auth/usrpwd", json.dumps(login))
        # the hub lets this login use only keys under its namespace
        conf.insert_json5("namespace", json.dumps(credential.namespace))
    if tls is not None:
        conf.insert_json5("transport/link/tls", json.dumps(tls.link_config(listen=False)))
    return conf


def open_with_retry(conf_factory: Any, timeout: float, stop: threading.Event) -> zenoh.Session:
    """``zenoh.open`` in client mode fails at once without a router (or with a login it
    refuses): retry until ``timeout``, then raise :class:`HubUnreachable`."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            return zenoh.open(conf_factory())
        except Exception as exc:
            if time.monotonic() >= deadline or stop.is_set():
                why = str(exc).split(" at ", 1)[0].strip()
                raise HubUnreachable(f"{why} within {timeout:g} s") from None
            time.sleep(0.2)


def plan_problem(
    msg: PlanAssignment, mission: str, robot: str, domain: Domain, at: XY | None
) -> str | None:
    """Why the agent must refuse ``msg`` (``at``: where the robot is, when the plan would
    start now); ``None`` when it may follow it."""
    if msg.mission != mission or msg.robot != robot:
        return f"plan for {msg.mission}/{msg.robot}, not {mission}/{robot}"
    g = domain.grid
    prev: XY | None = None
    for k, c in enumerate(msg.path):
        cell = (int(c[0]), int(c[1]))
        if not g.in_bounds(cell):
            return f"step {k}: cell {cell} is outside the {g.width}x{g.height} map"
        if not g.is_free(cell):
            return f"step {k}: cell {cell} is blocked"
        if prev is not None and abs(cell[0] - prev[0]) + abs(cell[1] - prev[1]) > 1:
            return f"step {k}: moves from {prev} to {cell}, more than one cell"
        prev = cell
    first = (int(msg.path[0][0]), int(msg.path[0][1]))
    if at is not None and first != at:
        return f"starts at {first}, the robot is at {at}"
    return None
