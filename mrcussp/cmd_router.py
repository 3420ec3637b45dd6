"""``mrcussp router``: a zenoh router in a Python process, standing in for ``zenohd``.

No ``zenohd`` binary is installable here (see ``shared/docs/zenoh-notes.md``). This command
accepts a subset of ``zenohd``'s flags (``-l/--listen``, ``-e/--connect``,
``--no-multicast-scouting``, ``--rest-http-port none``), so a router's command line can be
tried with ``mrcussp router`` in place of ``zenohd``. It configures no authentication:
``docker/compose.yaml`` runs no router, its service is the authenticated hub. The session
is opened in mode ``router`` with multicast scouting always off, runs until SIGTERM or
SIGINT, and is closed before the process exits.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from types import FrameType
from typing import TYPE_CHECKING

from mrcussp.errors import UsageError

if TYPE_CHECKING:
    import zenoh

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("router", help="run a zenoh router (stands in for zenohd / eclipse/zenoh)")
    p.add_argument(
        "-l",
        "--listen",
        action="append",
        default=None,
        metavar="ENDPOINT",
        help=f"endpoint to listen on, repeatable (default {DEFAULT_LISTEN})",
    )
    p.add_argument(
        "-e",
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="another router or peer to connect to, repeatable",
    )
    p.add_argument(
        "--no-multicast-scouting",
        action="store_true",
        help="as zenohd's flag; multicast scouting is always off here",
    )
    p.add_argument(
        "--rest-http-port",
        default="none",
        help="as zenohd's flag; only 'none' (this router has no REST plugin)",
    )
    p.set_defaults(func=run)


def router_config(listen: list[str], connect: list[str]) -> zenoh.Config:
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("router"))
    conf.insert_json5("listen/endpoints", json.dumps(listen))
    conf.insert_json5("connect/endpoints", json.dumps(connect))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


def run(args: argparse.Namespace) -> int:
    import zenoh

    if args.rest_http_port != "none":
        raise UsageError(
            f"--rest-http-port {args.rest_http_port}: this router has no REST plugin; use none"
        )
    listen = args.listen or [DEFAULT_LISTEN]
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        try:
            session = zenoh.open(router_config(listen, args.connect))
        except Exception as exc:
            raise UsageError(f"cannot open a zenoh router on {', '.join(listen)}: {exc}") from None
        try:
            print(f"mrcussp router: listening on {', '.join(listen)}", file=sys.stderr, flush=True)
            while not stop.wait(0.5):
                pass
        finally:
            session.close()
        print("mrcussp router: stopped", file=sys.stderr, flush=True)
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
    return 0
