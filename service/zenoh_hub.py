"""The service's zenoh session: the hub the robot agents connect to as clients.

Opened in the FastAPI lifespan (``listen`` on the configured endpoint, multicast scouting
off) and always closed in its ``finally``. With ``connect`` endpoints (a zenoh router, e.g.
the ``router`` container of ``docker/compose.yaml``) the session is instead a client of that
router, like the agents, retried until ``connect_timeout``; that router's configuration
then decides who may connect.

**Trust** (listening hub, docs/security.md). Every session authenticates with
user-password (``transport/auth/usrpwd``). zenoh reads the dictionary and the access-control
rules only when a session opens, and re-opening drops every connected robot for about half
a second; so the hub opens once, with the fixed pool of login *slots* of a
:class:`~service.missions.credentials.Keyring`, and never re-opens while a mission is
unfinished. Access control denies by default and confines slot ``k`` to its own key
namespace ``mrcussp/hub/<user k>/`` (the agent sets it as its session's ``namespace``, so
its keys read as usual): it may put, declare its liveliness token and subscribe there
only, and is sent only what the service puts there. The hub maps each namespace to the
robot whose slot it is (:meth:`Hub.admit`): it declares that robot's subscriber under its
namespace, puts that robot's plan and its mission's plan, sense requests, belief and status
there, and drops a sample whose key names a robot other than its namespace's. A released
slot is never issued again in its generation; when no mission is unfinished the pool starts
a new generation (re-opening then loses nothing: no robot of a live mission is connected).
Optional mTLS (``tls/`` endpoints) for hubs off loopback.

**Checks.** Subscriber callbacks run on zenoh's threads: a sample on a key of a robot not
in an unfinished mission is dropped there, before parsing, and so is a payload whose
mission or robot differs from its key; the rest is parsed into its :mod:`schemas` model
and handed to the event loop with ``call_soon_threadsafe``. The hub keeps only counters
per kind: nothing grows with what peers send.
"""

from __future__ import annotations

import asyncio
import json
import logging
import os
import secrets
import shutil
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import zenoh

from schemas.messages import KEY_PREFIX, Observation, Pose
from schemas.missions import HUB_NAMESPACE, AgentStatus, ZenohCredential, ZenohTls
from service.missions.credentials import Keyring

log = logging.getLogger("service.zenoh")

MODELS: dict[str, Any] = {"pose": Pose, "status": AgentStatus, "observation": Observation}
#: handler(kind, mission, robot, message, received_at); kind "alive" has message True/False
Handler = Callable[[str, str, str, Any, float], None]
#: (mission, robot) -> its login (``None``: the hub does not authenticate)
Admitted = dict[tuple[str, str], ZenohCredential | None]

#: what a slot may do under its namespace (puts and subscriptions, its liveliness token)
SLOT_MESSAGES = ["put", "declare_subscriber", "liveliness_token"]
LOOPBACK = ("127.0.0.1", "localhost", "[::1]", "::1")


def endpoint_host(endpoint: str) -> str:
    """``tcp/127.0.0.1:7447`` -> ``127.0.0.1``; raises ``ValueError`` on a malformed one."""
    proto, sep, rest = endpoint.partition("/")
    if not sep or proto not in ("tcp", "tls", "udp", "quic") or ":" not in rest:
        raise ValueError(
            f"zenoh endpoint {endpoint!r} must look like tcp/HOST:PORT or tls/HOST:PORT"
        )
    return rest.rsplit(":", 1)[0]


def slot_acl(logins: list[tuple[str, str]]) -> dict[str, Any]:
    """The ``access_control`` section: deny by default; each slot's login may use the keys
    under its own namespace only, in both directions."""
    rules: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    for k, (user, _) in enumerate(logins):
        keys = [f"{HUB_NAMESPACE}/{user}/**"]
        rules.append(_rule(f"k{k}", ["ingress", "egress"], SLOT_MESSAGES, keys))
        subjects.append({"id": f"s{k}", "usernames": [user]})
        policies.append({"id": f"p{k}", "rules": [f"k{k}"], "subjects": [f"s{k}"]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def _robots_of(mission: str) -> str:
    return f"{KEY_PREFIX}/{mission}/robots/*/*"


def _rule(rid: str, flows: list[str], messages: list[str], keys: list[str]) -> dict[str, Any]:
    return {
        "id": rid,
        "permission": "allow",
        "flows": flows,
        "messages": messages,
        "key_exprs": keys,
    }


def hub_config(
    listen: str,
    mode: str = "router",
    connect: list[str] | None = None,
    *,
    dictionary: str | None = None,
    acl: dict[str, Any] | None = None,
    login: tuple[str, str] | None = None,
    tls: ZenohTls | None = None,
) -> zenoh.Config:
    """The hub listening on ``listen``; or, given ``connect``, a client of those routers.
    ``dictionary``/``login``: user-password authentication; ``acl``: access control."""
    conf = zenoh.Config()
    if connect:
        mode, listen_on = "client", []
    else:
        listen_on = [listen]
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("listen/endpoints", json.dumps(listen_on))
    conf.insert_json5("connect/endpoints", json.dumps(connect or []))
    conf.insert_json5("scouting/multicast/enabled", "false")
    if login is not None or dictionary is not None:
        auth: dict[str, str] = {}
        if login is not None:
            auth["user"], auth["password"] = login
        if dictionary is not None:
            auth["dictionary_file"] = dictionary
        conf.insert_json5("transport/auth/usrpwd", json.dumps(auth))
    if acl is not None:
        conf.insert_json5("access_control", json.dumps(acl))
    if tls is not None:
        conf.insert_json5("transport/link/tls", json.dumps(tls.link_config(listen=not connect)))
    return conf


def _parts(key: str) -> tuple[str, str, str] | None:
    # mrcussp/v1/<mission>/robots/<robot>/<topic>
    p = key.split("/")
    if len(p) != 6 or p[0] != "mrcussp" or p[1] != "v1" or p[3] != "robots":
        return None
    return p[2], p[4], p[5]


class Hub:
    def __init__(
        self,
        listen: str,
        connect: list[str] | None = None,
        connect_timeout: float = 30.0,
        *,
        authenticate: bool = True,
        tls: ZenohTls | None = None,
        login: tuple[str, str] | None = None,
        keyring: Keyring | None = None,
    ) -> None:
        self.listen = listen
        self.connect = list(connect or [])
        self.connect_timeout = connect_timeout
        #: robots log in and access control applies (a listening hub only)
        self.authenticate = authenticate and not self.connect
        self.tls = tls
        self.login = login  #: the service's own login, as a client of ``connect``
        #: the robots' login slots (a random secret when none is given)
        self.keyring = keyring or Keyring(secrets.token_bytes(32))
        self.session: zenoh.Session | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._handler: Handler | None = None
        self._decl: list[Any] = []  #: the session's own subscribers
        #: one subscriber per admitted robot, with its key
        self._robot_subs: dict[tuple[str, str], tuple[str, Any]] = {}
        self._admitted: Admitted = {}
        self._keys: frozenset[tuple[str, str]] = frozenset()
        #: (mission, robot) -> its namespace ("" when the hub does not authenticate)
        self._ns: dict[tuple[str, str], str] = {}
        self._by_mission: dict[str, list[str]] = {}  #: mission -> its robots' namespaces
        self._reopen = asyncio.Lock()
        self._held: list[tuple[str, str]] | None = None  #: puts made while re-opening
        self._dir: Path | None = None
        self._own = ("mrcussp-service", secrets.token_hex(20))
        self.received = 0
        self.dropped = 0  #: unparsable payloads, or made after the loop closed
        self.rejected = 0  #: samples of robots not admitted, or whose key or payload lies
        self.reopens = 0  #: new generations of the login pool (no mission unfinished)

    # -- configuration ----------------------------------------------------------------------
    def _config(self) -> zenoh.Config:
        if self.connect:
            return hub_config("", connect=self.connect, login=self.login, tls=self.tls)
        if not self.authenticate:
            return hub_config(self.listen, tls=self.tls)
        assert self._dir is not None
        logins = self.keyring.logins()
        path = self._dir / f"users-{self.reopens}.txt"
        lines = [f"{self._own[0]}:{self._own[1]}"] + [f"{u}:{p}" for u, p in logins]
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write("\n".join(lines) + "\n")
        for old in self._dir.glob("users-*.txt"):
            if old != path:
                old.unlink()
        return hub_config(
            self.listen,
            dictionary=str(path),
            acl=slot_acl(logins),
            login=self._own,
            tls=self.tls,
        )

    # -- life ---------------------------------------------------------------------------------
    async def open(self, handler: Handler, admitted: Admitted | None = None) -> None:
        self._loop = asyncio.get_running_loop()
        self._handler = handler
        admitted = dict(admitted or {})
        if self.authenticate:
            self._dir = Path(tempfile.mkdtemp(prefix="mrcussp-hub-"))  # mode 0700
            self.keyring.retain(set(admitted))
            self.keyring.rotate()  # a new generation when no robot holds a slot
        self._set_admitted(admitted)  # the maps first: liveliness history comes at once
        self.session = await self._open()
        self._declare()
        self._set_admitted(admitted)  # and the robots' subscribers
        if self.connect:
            log.info("zenoh hub connected to the router", extra={"endpoint": self.connect})
        else:
            log.info(
                "zenoh hub listening",
                extra={"endpoint": self.listen, "authenticate": self.authenticate},
            )

    def _namespace(self, cred: ZenohCredential | None) -> str:
        if not self.authenticate or cred is None:
            return ""
        return cred.namespace + "/"

    def _set_admitted(self, admitted: Admitted) -> None:
        """Admit exactly these robots: their maps, and (authenticating) one subscriber each
        under its namespace, declared for a robot new here, undeclared for one gone."""
        self._admitted = dict(admitted)
        ns = {p: self._namespace(c) for p, c in admitted.items()}
        by_mission: dict[str, list[str]] = {}
        for (m, _), n in sorted(ns.items()):
            by_mission.setdefault(m, []).append(n)
        self._ns, self._by_mission = ns, by_mission
        self._keys = frozenset(admitted)
        s = self.session
        if s is None or not self.authenticate:
            return
        for p in [p for p in self._robot_subs if p not in ns]:
            _drop(self._robot_subs.pop(p)[1])
        for (m, r), n in ns.items():
            key = f"{n}{KEY_PREFIX}/{m}/robots/{r}/*"
            old = self._robot_subs.get((m, r))
            if old is not None and old[0] == key:
                continue
            if old is not None:
                _drop(old[1])
            self._robot_subs[(m, r)] = (key, s.declare_subscriber(key, self._on_sample))

    def _declare(self) -> None:
        s = self.session
        assert s is not None
        if self.authenticate:  # robots' keys: under their slot's namespace
            alive = f"{HUB_NAMESPACE}/*/{KEY_PREFIX}/*/robots/*/alive"
        else:
            self._decl.append(s.declare_subscriber(_robots_of("*"), self._on_sample))
            alive = f"{KEY_PREFIX}/*/robots/*/alive"
        self._decl.append(s.liveliness().declare_subscriber(alive, self._on_alive, history=True))

    async def _open(self) -> zenoh.Session:
        if not self.connect:
            return await asyncio.to_thread(zenoh.open, self._config())
        # a client fails at once while no router answers: retry (the router may start later)
        deadline = time.monotonic() + self.connect_timeout
        tries = 0
        while True:
            try:
                return await asyncio.to_thread(zenoh.open, self._config())
            except Exception as exc:
                if time.monotonic() >= deadline:
                    raise RuntimeError(
                        f"no zenoh router reachable at {', '.join(self.connect)}"
                        f" within {self.connect_timeout:g} s: {exc}"
                    ) from None
                if tries == 0:
                    log.info("waiting for the zenoh router", extra={"endpoint": self.connect})
                tries += 1
                await asyncio.sleep(0.5)

    async def admit(self, admitted: Admitted) -> None:
        """Admit exactly these robots (and revoke the others), on the open session: nothing
        connected is dropped. Only when no robot is admitted any more does the login pool
        start a new generation, and the session re-open with it (the agents of ended
        missions are then refused at connect)."""
        async with self._reopen:
            admitted = dict(admitted)
            if self.authenticate:
                self.keyring.retain(set(admitted))
            if self.session is None or admitted == self._admitted:
                self._set_admitted(admitted)
                return
            if not (self.authenticate and not admitted and self.keyring.rotate()):
                self._set_admitted(admitted)
                return
            self._held = []
            try:
                s, self.session = self.session, None
                self._set_admitted({})
                self._undeclare()
                await asyncio.to_thread(s.close)
                self.reopens += 1
                self.session = await self._open()
                self._declare()
            finally:
                held, self._held = self._held or [], None
            for k, payload in held:
                self.put(k, payload)
            log.info("zenoh hub re-opened: a new generation of logins")

    def _undeclare(self) -> None:
        for d in [*self._decl, *(sub for _, sub in self._robot_subs.values())]:
            _drop(d)
        self._decl.clear()
        self._robot_subs.clear()

    # -- input (zenoh threads) ----------------------------------------------------------------
    def _deliver(self, kind: str, mission: str, robot: str, msg: Any, at: float) -> None:
        loop, h = self._loop, self._handler
        if loop is None or h is None:
            return
        try:
            loop.call_soon_threadsafe(h, kind, mission, robot, msg, at)
        except RuntimeError:  # the loop is closed: the service is stopping
            self.dropped += 1

    def _sender(self, key: str) -> tuple[str, str, str] | None:
        """``(mission, robot, topic)`` of a robot's key, when the namespace it came in
        (none, when not authenticating) is that robot's; else ``None``."""
        ns = ""
        if self.authenticate:
            p = key.split("/", 3)
            if len(p) != 4 or f"{p[0]}/{p[1]}" != HUB_NAMESPACE:
                return None
            ns, key = f"{HUB_NAMESPACE}/{p[2]}/", p[3]
        parts = _parts(key)
        if parts is None or self._ns.get((parts[0], parts[1])) != ns:
            return None
        return parts

    def _on_sample(self, sample: zenoh.Sample) -> None:
        at = time.time()
        parts = self._sender(str(sample.key_expr))
        if parts is None:
            self.rejected += 1
            return
        mission, robot, topic = parts
        model = MODELS.get(topic)
        if model is None:
            return
        try:
            msg = model.model_validate_json(sample.payload.to_bytes())
        except Exception:
            self.dropped += 1
            return
        if msg.mission != mission or (
            robot not in msg.robots if topic == "observation" else msg.robot != robot
        ):
            self.rejected += 1
            return
        self.received += 1
        self._deliver(topic, mission, robot, msg, at)

    def _on_alive(self, sample: zenoh.Sample) -> None:
        parts = self._sender(str(sample.key_expr))
        if parts is None or parts[2] != "alive":
            self.rejected += 1
            return
        mission, robot, _ = parts
        alive = sample.kind == zenoh.SampleKind.PUT
        self._deliver("alive", mission, robot, alive, time.time())

    # -- output -------------------------------------------------------------------------------
    def put(self, key: str, payload: str) -> None:
        """Put ``key`` (a mission's or a robot's, as :mod:`schemas.messages` writes them)
        where its robots hear it: under each admitted robot's namespace."""
        if self._held is not None:
            self._held.append((key, payload))
            return
        s = self.session
        if s is None:
            return
        if not self.authenticate:
            s.put(key, payload)
            return
        p = key.split("/")
        if len(p) == 4:  # mrcussp/v1/<mission>/<topic>: to each robot of the mission
            targets = self._by_mission.get(p[2], [])
        elif len(p) == 6 and p[3] == "robots":  # .../robots/<robot>/<topic>: to that robot
            n = self._ns.get((p[2], p[4]))
            targets = [] if n is None else [n]
        else:
            targets = []
        for n in targets:
            s.put(n + key, payload)

    async def close(self) -> None:
        s, self.session = self.session, None
        self._handler = None
        if self._dir is not None:
            shutil.rmtree(self._dir, ignore_errors=True)
            self._dir = None
        if s is None:
            return
        self._undeclare()
        await asyncio.to_thread(s.close)
        log.info("zenoh hub closed")


def _drop(d: Any) -> None:
    try:
        d.undeclare()
    except Exception:
        pass
