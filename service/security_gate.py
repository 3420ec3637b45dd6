"""Admission of one HTTP request, before its body is read: Host, identity, role, rate.

:class:`Guard` is called by the ASGI middleware (``service.middleware``) for every request;
it answers with the caller (a :class:`~service.auth.Principal`, stored in
``request.state.principal`` for the routes) or a :class:`Denial`:

- 400 ``bad_host`` for a ``Host`` outside ``allowed_hosts`` (DNS rebinding);
- 401 ``unauthorized`` with ``WWW-Authenticate: Bearer`` when no valid token or session;
- 403 ``forbidden`` when the caller's role is below the one the route needs;
- 429 ``rate_limited`` with ``Retry-After`` past the caller's request rate or live missions.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from service.auth import (
    SESSION_COOKIE,
    Principal,
    RateLimiter,
    Role,
    Sessions,
    SolveQuota,
    TokenTable,
    required_role,
    retry_after,
)
from service.settings import Settings

#: The caller when authentication is off (loopback only): may do everything.
ANONYMOUS = Principal("anonymous", Role.admin)


@dataclass(frozen=True)
class Denial:
    status: int
    error: str
    message: str
    headers: tuple[tuple[str, str], ...] = ()
    field: str | None = None  #: the offending input of a 422


def host_name(value: str) -> str:
    """The name of a ``Host`` header, without port, lower case: ``[::1]:8000`` -> ``::1``."""
    v = value.strip().lower()
    if v.startswith("["):
        end = v.find("]")
        return v[1:end] if end > 0 else v
    if v.count(":") == 1:
        v = v.split(":", 1)[0]
    return v.rstrip(".")


def cookie(headers: dict[str, str], name: str) -> str | None:
    """One cookie's value from the ``cookie`` header (no other parsing is needed)."""
    for part in headers.get("cookie", "").split(";"):
        k, sep, v = part.strip().partition("=")
        if sep and k == name:
            return v
    return None


EVENT_ID_DIGITS = 18  #: an event id fits an int64


def event_id(value: str | None) -> int:
    """``Last-Event-ID``: the sequence number a stream resumes after (0: from the start,
    when absent or empty). Anything but a decimal of at most 18 digits raises
    ``ValueError``. The one rule: the gate answers 422 with it, the events route reads it.

    >>> event_id(None), event_id(""), event_id("42")
    (0, 0, 42)
    >>> event_id("12abc")
    Traceback (most recent call last):
    ValueError: '12abc' is not an event id (a decimal of at most 18 digits)
    """
    if not value:
        return 0
    if not (value.isascii() and value.isdigit() and len(value) <= EVENT_ID_DIGITS):
        shown = value[:20] + ("..." if len(value) > 20 else "")
        raise ValueError(f"{shown!r} is not an event id (a decimal of at most 18 digits)")
    return int(value)


#: Headers the routes read as numbers, and their parsers (each raises ``ValueError``).
NUMERIC_HEADERS = {"last-event-id": event_id}


def bad_header(headers: dict[str, str]) -> Denial | None:
    """A 422 for a numeric header its parser refuses (parsed safely here, before the route)."""
    for name, parse in NUMERIC_HEADERS.items():
        try:
            parse(headers.get(name))
        except ValueError as exc:
            return Denial(422, "invalid_request", str(exc), field=f"header.{name}")
    return None


@dataclass
class Guard:
    settings: Settings
    tokens: TokenTable
    sessions: Sessions
    limiter: RateLimiter
    solves: SolveQuota
    hosts: frozenset[str] = field(default_factory=frozenset)

    @classmethod
    def build(cls, settings: Settings, tokens: TokenTable) -> Guard:
        return cls(
            settings=settings,
            tokens=tokens,
            sessions=Sessions(ttl=settings.session_ttl),
            limiter=RateLimiter(settings.rate_limit, settings.rate_burst),
            solves=SolveQuota(settings.max_solves_per_token),
            hosts=settings.allowed_host_names,
        )

    def identify(self, headers: dict[str, str]) -> Principal | None:
        """The caller from ``Authorization: Bearer`` or, failing that, the session cookie."""
        auth = headers.get("authorization", "")
        scheme, _, cred = auth.partition(" ")
        if scheme.lower() == "bearer" and cred.strip():
            return self.tokens.lookup(cred.strip())
        sid = cookie(headers, SESSION_COOKIE)
        if sid:
            return self.sessions.lookup(sid)
        return None

    def admit(self, scope: dict[str, Any], headers: dict[str, str]) -> Principal | Denial | None:
        """The caller (``None`` on an open route, unauthenticated), or why not."""
        bad = bad_header(headers)
        if bad is not None:
            return bad
        host = headers.get("host")
        if host is None or host_name(host) not in self.hosts:
            return Denial(
                400,
                "bad_host",
                f"Host {host!r} is not served here; allowed: {', '.join(sorted(self.hosts))}"
                " (set MRCUSSP_ALLOWED_HOSTS)",
            )
        need = required_role(scope["method"], scope["path"])
        if not self.settings.auth:
            who: Principal | None = ANONYMOUS
        else:
            who = self.identify(headers)
        if need is None:
            return who
        if who is None:
            return Denial(
                401,
                "unauthorized",
                "authentication required: send 'Authorization: Bearer <token>'",
                (("www-authenticate", 'Bearer realm="mrcussp"'),),
            )
        if who.role < need:
            return Denial(
                403,
                "forbidden",
                f"{scope['method']} {scope['path']} needs the {need.name} role;"
                f" token {who.name!r} is {who.role.name}",
            )
        wait = self.limiter.take(who.name)
        if wait > 0:
            return Denial(
                429,
                "rate_limited",
                f"token {who.name!r} is over {self.settings.rate_limit:g} requests per second",
                (("retry-after", retry_after(wait)),),
            )
        if scope["method"] == "POST" and scope["path"] == "/missions":
            over = self._missions_over(scope, who)
            if over is not None:
                return over
        return who

    def _missions_over(self, scope: dict[str, Any], who: Principal) -> Denial | None:
        app = scope.get("app")
        mgr = getattr(getattr(app, "state", None), "missions", None)
        live_count = getattr(mgr, "live_count", None)
        if live_count is None:  # the manager predates per-owner counts
            return None
        cap = self.settings.max_missions_per_token
        if live_count(who.name) >= cap:
            return Denial(
                429,
                "rate_limited",
                f"token {who.name!r} already has {cap} live missions",
                (("retry-after", "10"),),
            )
        return None
