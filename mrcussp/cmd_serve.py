"""``mrcussp serve``: the planning service on uvicorn (settings also from ``MRCUSSP_*``).

Authentication is on (docs/security.md): tokens come from ``MRCUSSP_TOKENS_FILE``; with no
file, one operator token is generated and printed once, with the dashboard's address.
``--no-auth`` turns authentication off, and is refused unless the bind address is loopback.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from mrcussp.errors import UsageError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("serve", help="run the planning service (FastAPI on uvicorn)")
    p.add_argument("--host", default=None, help="bind address (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=None, help="TCP port (default 8000; 0: any free)")
    p.add_argument(
        "--workers", type=int, default=None, help="solver processes (or Ray tasks in flight)"
    )
    p.add_argument(
        "--solver",
        default=None,
        metavar="local|ray|ray://HOST:PORT",
        help="where solves run: local spawn processes (default), Ray tasks on a private Ray"
        " cluster on 127.0.0.1, or on the Ray cluster whose head is HOST:PORT"
        " (needs the ray extra; docs/scaling.md)",
    )
    p.add_argument("--log-level", default=None, help="debug, info, warning, error")
    p.add_argument(
        "--tokens-file",
        default=None,
        help="tokens file (default MRCUSSP_TOKENS_FILE; none:"
        " one operator token is generated and printed)",
    )
    p.add_argument(
        "--no-auth",
        action="store_true",
        help="no authentication: anyone who reaches the port may command the robots"
        " (refused unless --host is a loopback address)",
    )
    p.add_argument(
        "--foxglove",
        default=None,
        metavar="[HOST:]PORT",
        help="also stream live missions to the Foxglove app on this WebSocket port (127.0.0.1"
        " unless HOST is given; the same tokens: ws://127.0.0.1:PORT/?token=TOKEN)",
    )
    p.add_argument("--ssl-certfile", default=None, help="serve HTTPS with this certificate")
    p.add_argument("--ssl-keyfile", default=None, help="the certificate's private key")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import uvicorn
    from pydantic import ValidationError
    from uvicorn.config import STARTUP_FAILURE

    from service.app import create_app
    from service.auth import Role, TokenFileError, TokenTable, new_token
    from service.logs import configure
    from service.settings import Settings

    # argparse values are untyped; Settings validates each one (a bad one is a UsageError)
    overrides: dict[str, Any] = {
        k: v
        for k, v in (
            ("host", args.host),
            ("port", args.port),
            ("workers", args.workers),
            ("solver", args.solver),
            ("log_level", args.log_level),
            ("tokens_file", args.tokens_file),
            ("auth", False if args.no_auth else None),
            ("foxglove", args.foxglove),
        )
        if v is not None
    }
    try:
        settings = Settings(**overrides)
    except ValidationError as exc:
        raise UsageError("; ".join(str(e["msg"]) for e in exc.errors())) from None
    if settings.solver != "local":
        from service.ray_cluster import import_ray

        try:
            import_ray(f"--solver {settings.solver}")
        except RuntimeError as exc:
            raise UsageError(str(exc)) from None
    configure(settings.log_level)
    generated: str | None = None
    try:
        if settings.tokens_file:
            tokens = TokenTable.load(settings.tokens_file)
        else:
            generated = new_token()
            tokens = TokenTable().add("operator", Role.operator, token=generated)
    except TokenFileError as exc:
        raise UsageError(str(exc)) from None
    scheme = "https" if args.ssl_certfile else "http"
    host = f"[{settings.host}]" if ":" in settings.host else settings.host
    url = f"{scheme}://{host}:{settings.port}/"
    if not settings.auth:
        print(f"mrcussp serve: {url} WITHOUT authentication (loopback only)", flush=True)
    elif generated is not None:
        # printed once, to stdout (the logs go to stderr); only its hash stays in memory
        print(f"mrcussp serve: dashboard {url}\n  operator token: {generated}", flush=True)
    else:
        print(f"mrcussp serve: dashboard {url} (tokens from {settings.tokens_file})", flush=True)
    bind = settings.foxglove_bind
    if bind is not None:
        ws = "wss" if args.ssl_certfile else "ws"
        fh = f"[{bind[0]}]" if ":" in bind[0] else bind[0]
        print(f"  foxglove: {ws}://{fh}:{bind[1]}/?token=TOKEN (viewer role or above)", flush=True)
    sys.stdout.flush()
    app = create_app(settings, tokens)
    if args.ssl_certfile:  # the Foxglove server serves wss with the same certificate
        app.state.tls_files = (args.ssl_certfile, args.ssl_keyfile)
    config = uvicorn.Config(
        app,
        host=settings.host,
        port=settings.port,
        log_config=None,
        access_log=False,
        lifespan="on",
        timeout_graceful_shutdown=max(1, int(settings.shutdown_grace)),
        limit_concurrency=settings.max_connections,
        timeout_keep_alive=5,
        ssl_certfile=args.ssl_certfile,
        ssl_keyfile=args.ssl_keyfile,
        server_header=False,
    )
    try:
        uvicorn.Server(config).run()
    except SystemExit as exc:  # uvicorn's startup failure (3) would read as our exit 3
        if exc.code == STARTUP_FAILURE:
            raise UsageError(f"the service could not start on {url} (see the log above)") from None
        raise
    return 0
