"""Service settings, read from ``MRCUSSP_*`` environment variables (pydantic-settings)."""

from __future__ import annotations

import ipaddress
import os
from pathlib import Path

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from schemas.mapping import Limits
from schemas.missions import MissionRequest


def _default_workers() -> int:
    return max(1, min(8, os.cpu_count() or 1))


def default_state_dir() -> str:
    """``$XDG_STATE_HOME/mrcussp`` (default ``~/.local/state/mrcussp``): private to the user,
    unlike a folder under the shared system temporary directory."""
    base = os.environ.get("XDG_STATE_HOME") or os.path.join(Path.home(), ".local", "state")
    return os.path.join(base, "mrcussp")


def is_loopback(host: str) -> bool:
    """Is ``host`` (a bind address or a Host name) a loopback one?"""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def private_dir(path: str | Path) -> Path:
    """Create ``path`` (mode 0700) or tighten it to 0700; refuse one owned by another user."""
    p = Path(path)
    p.mkdir(mode=0o700, parents=True, exist_ok=True)
    st = p.stat()
    if hasattr(os, "getuid") and st.st_uid != os.getuid():
        raise PermissionError(f"state directory {str(p)!r} belongs to another user")
    if st.st_mode & 0o077:
        p.chmod(0o700)
    return p


def _bind(v: str) -> tuple[str, int]:
    """``PORT`` (127.0.0.1), ``HOST:PORT`` or ``[V6]:PORT`` -> ``(host, port)``."""
    host, sep, port = v.rpartition(":")
    host = host.strip("[]") if sep else "127.0.0.1"
    if not (port.isdigit() and 0 <= int(port) <= 65535 and host):
        raise ValueError(f"foxglove must be PORT or HOST:PORT, not {v!r}")
    return host, int(port)


class Settings(BaseSettings):
    """Every knob of the service; e.g. ``MRCUSSP_WORKERS=2 MRCUSSP_MAX_TIME_LIMIT=5``."""

    model_config = SettingsConfigDict(env_prefix="MRCUSSP_", extra="ignore")

    host: str = "127.0.0.1"
    port: int = Field(default=8000, ge=0, le=65535)
    #: where solves run: ``local`` (``spawn`` processes here), ``ray`` (Ray tasks on a
    #: private Ray cluster on 127.0.0.1) or ``ray://HOST:PORT`` (Ray tasks on the cluster
    #: whose head is at HOST:PORT; docs/scaling.md)
    solver: str = "local"
    #: solver processes (``spawn``), or Ray tasks in flight; each runs one solve at a time
    workers: int = Field(default_factory=_default_workers, ge=1, le=64)
    #: requests allowed to wait for a busy worker; one more gets 503 + Retry-After
    queue_limit: int = Field(default=8, ge=0, le=10_000)
    retry_after: int = Field(default=1, ge=1, le=3600, description="seconds, on a 503")
    #: the budget of a solve that asks for none, and the cap on what a request may ask
    default_time_limit: float = Field(default=10.0, gt=0)
    max_time_limit: float = Field(default=60.0, gt=0)
    #: wall-clock slack past the budget before a worker is killed and replaced
    grace_seconds: float = Field(default=2.0, ge=0)
    max_body_bytes: int = Field(default=4 * 1024 * 1024, ge=1024)
    max_cells: int = Field(default=65_536, ge=1)
    max_side: int = Field(default=1024, ge=1)
    max_robots: int = Field(default=64, ge=1)
    max_objectives: int = Field(default=8, ge=1)
    max_path: int = Field(default=10_000, ge=1)
    log_level: str = "info"
    # -- trust boundary (docs/security.md) -----------------------------------------------
    #: tokens file: one ``<name> <role> <token or sha256:hex>`` per line ("" : none; then
    #: ``mrcussp serve`` generates one operator token and prints it)
    tokens_file: str = ""
    #: authentication; off only with ``mrcussp serve --no-auth`` and only on loopback
    auth: bool = True
    #: Host header names accepted (any port), comma-separated; anything else is a 400
    #: (a DNS-rebinding page reaches the service under its own name)
    allowed_hosts: str = "127.0.0.1,localhost,::1"
    #: seconds a dashboard login session lasts
    session_ttl: float = Field(default=3600.0, gt=0)
    #: per token: requests per second (bucket of ``rate_burst``), concurrent solves
    #: (queued or running), live missions; over any: 429 + Retry-After
    rate_limit: float = Field(default=50.0, gt=0)
    rate_burst: int = Field(default=100, ge=1)
    max_solves_per_token: int = Field(default=4, ge=1)
    max_missions_per_token: int = Field(default=8, ge=1)
    #: seconds to receive a whole request body; a slower one is dropped (408)
    body_timeout: float = Field(default=10.0, gt=0)
    #: connections (and requests) at once; more get 503 from uvicorn
    max_connections: int = Field(default=2048, ge=1)
    #: bodies up to this size are parsed in the service's parse thread; larger ones in the
    #: solver process that runs them (a big parse holds the GIL: it would stall the loop)
    loop_parse_bytes: int = Field(default=64 * 1024, ge=0)
    #: seconds a solver process may spend parsing a large body, on top of the budget
    parse_seconds: float = Field(default=10.0, ge=0)
    #: jobs of at most this many cells x robots use the short lane (never behind long ones)
    short_job_size: int = Field(default=4096, ge=0)
    #: serve ``/docs`` (Swagger UI loads its assets from a CDN: off by default)
    docs: bool = False
    #: seconds the shutdown waits for running solves before killing the workers
    shutdown_grace: float = Field(default=5.0, ge=0)
    #: live missions (docs/missions.md): the zenoh hub the agents connect to ("" disables)
    zenoh_listen: str = "tcp/127.0.0.1:7447"
    #: zenoh router endpoints, comma-separated (e.g. ``tcp/router:7447``): when set, the
    #: service is a client of that router, as the agents are, and ``zenoh_listen`` is unused
    zenoh_connect: str = ""
    #: seconds the service retries reaching the router at start-up (with ``zenoh_connect``)
    zenoh_connect_timeout: float = Field(default=30.0, gt=0)
    #: private state directory (mode 0700), home of the default missions database
    state_dir: str = Field(default_factory=default_state_dir)
    #: SQLite file of the live missions (created on the first mission; "" : in state_dir)
    missions_db: str = ""
    #: planning budget of one mission round, and how long a mission waits for its robots
    mission_time_limit: float = Field(default=30.0, gt=0)
    mission_start_timeout: float = Field(default=30.0, gt=0)
    mission_sense_timeout: float = Field(default=5.0, gt=0)
    #: the Foxglove live server (``service/foxglove_live.py``): ``PORT`` (on 127.0.0.1) or
    #: ``HOST:PORT`` (``[::1]:PORT``), same tokens as the HTTP API; "" : off
    foxglove: str = ""
    #: a mission created at start-up unless one with its id exists (JSON of a
    #: ``MissionRequest`` with an ``id``, the one the agents are started with)
    startup_mission: MissionRequest | None = None

    @field_validator("startup_mission")
    @classmethod
    def _startup_mission_has_id(cls, v: MissionRequest | None) -> MissionRequest | None:
        if v is not None and v.id is None:
            raise ValueError('needs an "id": the agents are started with the mission id')
        return v

    @field_validator("foxglove")
    @classmethod
    def _foxglove_bind(cls, v: str) -> str:
        if v:
            _bind(v)
        return v

    @field_validator("solver")
    @classmethod
    def _solver_known(cls, v: str) -> str:
        if v in ("local", "ray") or (v.startswith("ray://") and len(v) > len("ray://")):
            return v
        raise ValueError(f"solver must be local, ray or ray://HOST:PORT, not {v!r}")

    @model_validator(mode="after")
    def _trust(self) -> Settings:
        if not self.auth and not is_loopback(self.host):
            raise ValueError(
                f"authentication may be off only on a loopback address, not {self.host!r}"
            )
        if not self.missions_db:
            self.missions_db = os.path.join(self.state_dir, "missions.sqlite3")
        return self

    @property
    def allowed_host_names(self) -> frozenset[str]:
        return frozenset(h.strip().lower() for h in self.allowed_hosts.split(",") if h.strip())

    @property
    def ray_address(self) -> str | None:
        """The Ray head to join (``solver=ray://HOST:PORT``), or None (a private cluster)."""
        return self.solver.removeprefix("ray://") if self.solver.startswith("ray://") else None

    @property
    def foxglove_bind(self) -> tuple[str, int] | None:
        """``(host, port)`` of the Foxglove live server, or None (off)."""
        return _bind(self.foxglove) if self.foxglove else None

    @property
    def zenoh_connect_endpoints(self) -> list[str]:
        return [e.strip() for e in self.zenoh_connect.split(",") if e.strip()]

    @property
    def limits(self) -> Limits:
        return Limits(
            max_cells=self.max_cells,
            max_side=self.max_side,
            max_robots=self.max_robots,
            max_objectives=self.max_objectives,
            max_path=self.max_path,
        )

    def budget(self, requested: float | None) -> float:
        """The time budget of one solve: what was asked, capped by the server."""
        asked = self.default_time_limit if requested is None else requested
        return min(asked, self.max_time_limit)
