"""Live missions for the Foxglove app: a Foxglove WebSocket protocol server
(``mrcussp serve --foxglove [HOST:]PORT``), authenticated as the HTTP API is.

Why not the SDK's own server: ``foxglove.start_server`` (foxglove-sdk 0.30) has no hook in
the opening handshake (its ``ServerListener`` is told of subscriptions after a client is
connected and has been sent ``serverInfo`` and the channel list; its ``Client`` carries only
an id), and it listens on TCP only, so a relay in front of it would talk to a port any local
user could reach as well. So this module speaks the published protocol itself
(``foxglove.websocket.v1``; also accepted under the SDK's name ``foxglove.sdk.v1``, the
same protocol so far, which newer Foxglove apps and bridges ask for: ``serverInfo``,
``advertise``/``unadvertise``, ``subscribe``/``unsubscribe``, binary message data) on the
``websockets`` library, and takes from the SDK what it is for: the message types, their
protobuf encoding and their schemas (through :mod:`service.foxglove_scene`, the mapping the
MCAP recordings use: the same topics, schemas and messages).

Admission, before any byte of mission data: the handshake request goes through the HTTP
API's :class:`~service.security_gate.Guard` as ``GET /missions/{id}/foxglove`` (or
``GET /foxglove``), so the ``Host`` check, the token table, the roles (``viewer`` suffices)
and the rate limit are the HTTP API's own; a refusal is the HTTP answer (401 with
``WWW-Authenticate: Bearer``, 403, 400, 429) and no WebSocket is opened. The token comes in
``Authorization: Bearer`` or, since a browser's WebSocket (the Foxglove app's) cannot set
headers, in the URL: ``ws://127.0.0.1:8765/?token=TOKEN``. Dashboard session cookies are not
accepted here (a page on another site could otherwise ride on them).

What a connection shows:

* ``/missions/{id}``: that mission (404 if unknown), from its first event to its end;
* ``/``: the newest unfinished mission, waiting for one if there is none; after it ends, the
  next one created (its channels replace the old ones).

The mission's history (every persisted event so far) follows the client's first
subscription (or :data:`SUBSCRIBE_WAIT` seconds), so that a client that subscribes at once
misses none of it.

Every topic of the mission is advertised at once (:meth:`MissionScene.channels`); the map,
landmarks and belief are sent at the start, then each event and pose as the service's
event stream (:class:`~service.missions.events.EventLog`, the SSE broker) delivers it: one
stream reader per connection, under the same caps as the SSE clients. The last message of
each channel is kept and sent to a client when it subscribes (the map is sent once).
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import json
import logging
import ssl
import struct
import time
from collections.abc import AsyncIterator, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import parse_qs, unquote, urlsplit

from fastapi import FastAPI
from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response
from websockets.typing import Subprotocol

from service.foxglove_scene import ChannelSpec, Message, MissionScene, grid_yaw, step_of
from service.missions.events import TooManyStreams
from service.security_gate import Denial, Guard

log = logging.getLogger("service.foxglove")

SUBPROTOCOLS = [Subprotocol("foxglove.websocket.v1"), Subprotocol("foxglove.sdk.v1")]
MESSAGE_DATA = 0x01  #: binary opcode of a message (subscription id u32, time u64, payload)
MAX_CLIENT_MESSAGE = 64 * 1024  #: a client sends only small JSON (subscriptions)
MAX_CLIENTS = 256  #: connections at once; one more gets 503
MAX_ID = 64  #: the longest mission id a path may name (as ``GET /missions/{id}``)
WAIT_POLL = 0.5  #: seconds between looks for a mission to show
SUBSCRIBE_WAIT = 2.0  #: seconds the history waits for a client's first subscription


def _status(level: int, message: str) -> str:
    return json.dumps({"op": "status", "level": level, "message": message})


@dataclass
class Session:
    """One client's channels and subscriptions (the protocol's state on the server side)."""

    ws: ServerConnection
    next_id: int = 1
    by_topic: dict[str, tuple[int, ChannelSpec]] = field(default_factory=dict)
    subs: dict[int, int] = field(default_factory=dict)  #: subscription id -> channel id
    sub_of: dict[int, int] = field(default_factory=dict)  #: channel id -> subscription id
    latest: dict[int, Message] = field(default_factory=dict)  #: channel id -> last message
    subscribed: asyncio.Event = field(default_factory=asyncio.Event)  #: since the advertise

    async def advertise(self, specs: Sequence[ChannelSpec]) -> None:
        """Replace the advertised channels by ``specs`` (unadvertise the old ones)."""
        old = [cid for cid, _ in self.by_topic.values()]
        self.by_topic.clear()
        self.subs.clear()
        self.sub_of.clear()
        self.latest.clear()
        self.subscribed.clear()
        if old:
            await self.ws.send(json.dumps({"op": "unadvertise", "channelIds": old}))
        chans = []
        for s in specs:
            cid, self.next_id = self.next_id, self.next_id + 1
            self.by_topic[s.topic] = (cid, s)
            text = s.schema.decode() if s.schema_encoding == "jsonschema" else None
            chans.append(
                {
                    "id": cid,
                    "topic": s.topic,
                    "encoding": s.message_encoding,
                    "schemaName": s.schema_name,
                    "schema": text if text is not None else base64.b64encode(s.schema).decode(),
                    "schemaEncoding": s.schema_encoding,
                }
            )
        await self.ws.send(json.dumps({"op": "advertise", "channels": chans}))

    async def publish(self, msgs: Sequence[Message]) -> None:
        for m in msgs:
            cid, spec = self.by_topic[m.channel.topic]
            if spec != m.channel:  # one mapping: a message fits the channel advertised
                raise RuntimeError(f"{m.channel.topic}: schema differs from the advertised one")
            self.latest[cid] = m
            sub = self.sub_of.get(cid)
            if sub is not None:
                await self.ws.send(_frame(sub, m))

    async def on_text(self, text: str) -> None:
        """A client's JSON message: subscribe and unsubscribe; anything else is answered
        with a status message."""
        try:
            msg = json.loads(text)
            op = msg["op"] if isinstance(msg, dict) else msg[""]
        except (ValueError, TypeError, KeyError, IndexError):
            await self.ws.send(_status(2, "not a JSON object with an 'op'"))
            return
        if op == "subscribe":
            for s in _items(msg.get("subscriptions"), dict):
                sid, cid = s.get("id"), s.get("channelId")
                known = any(c == cid for c, _ in self.by_topic.values())
                if not (isinstance(sid, int) and isinstance(cid, int) and known):
                    await self.ws.send(_status(1, f"bad subscription {json.dumps(s)[:200]}"))
                    continue
                if sid in self.subs or cid in self.sub_of:
                    await self.ws.send(_status(1, f"subscription {sid} or channel {cid} taken"))
                    continue
                self.subs[sid], self.sub_of[cid] = cid, sid
                self.subscribed.set()
                if cid in self.latest:
                    await self.ws.send(_frame(sid, self.latest[cid]))
        elif op == "unsubscribe":
            for sid in _items(msg.get("subscriptionIds"), int):
                cid = self.subs.pop(sid, None)
                if cid is not None:
                    self.sub_of.pop(cid, None)
        else:
            await self.ws.send(_status(1, f"unsupported operation {str(op)[:64]!r}"))


def _items(v: Any, kind: type) -> list[Any]:
    """The elements of a client's list that are of ``kind`` (anything else is ignored)."""
    return [x for x in v if isinstance(x, kind)] if isinstance(v, list) else []


def _frame(sub: int, m: Message) -> bytes:
    return struct.pack("<BIQ", MESSAGE_DATA, sub, m.t_ns) + m.data


def parse_sse(chunk: bytes) -> Iterator[tuple[str, dict[str, Any]]]:
    """``(event, data)`` of each server-sent event in a chunk of the mission event stream.

    >>> list(parse_sse(b'id: 3\\nevent: plan\\ndata: {"step": 1}\\n\\nevent: ka\\ndata: {}\\n\\n'))
    [('plan', {'step': 1}), ('ka', {})]
    """
    for block in chunk.decode().split("\n\n"):
        kind, data = "", None
        for line in block.split("\n"):
            key, _, value = line.partition(": ")
            if key == "event":
                kind = value
            elif key == "data":
                with contextlib.suppress(ValueError):
                    data = json.loads(value)
        if kind and isinstance(data, dict):
            yield kind, data


def handshake_headers(request: Request) -> dict[str, str]:
    """The request's headers for the guard: lower-case names, no cookie, and a ``?token=``
    in the URL as ``Authorization: Bearer`` (unless the request has that header)."""
    headers = {k.lower(): v for k, v in request.headers.raw_items() if k.lower() != "cookie"}
    token = parse_qs(urlsplit(request.path).query).get("token")
    if token and "authorization" not in headers:
        headers["authorization"] = f"Bearer {token[0]}"
    return headers


def mission_of(path: str) -> str | None | bool:
    """The mission a path asks for: an id, ``None`` (``/``: the newest), ``False`` (no such
    path)."""
    p = unquote(urlsplit(path).path).rstrip("/")
    if p == "":
        return None
    head, _, mid = p.rpartition("/")
    return mid if head == "/missions" and 0 < len(mid) <= MAX_ID else False


class FoxgloveLive:
    """The server: :meth:`start` listens, :meth:`close` ends every connection."""

    def __init__(self, app: FastAPI, guard: Guard, host: str, port: int) -> None:
        self.app, self.guard, self.host, self.port = app, guard, host, port
        self.server: Server | None = None
        self.clients = 0
        self.session_id = str(time.time_ns())
        self._tls = False

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{'wss' if self._tls else 'ws'}://{host}:{self.port}/"

    async def start(self, tls: ssl.SSLContext | None = None) -> None:
        self._tls = tls is not None
        self.server = await serve(
            self._handle,
            self.host,
            self.port,
            subprotocols=SUBPROTOCOLS,
            process_request=self._admit,
            max_size=MAX_CLIENT_MESSAGE,
            compression=None,
            server_header=None,
            ssl=tls,
        )
        self.port = int(self.server.sockets[0].getsockname()[1])
        log.info("foxglove live server", extra={"url": self.url})

    async def close(self) -> None:
        if self.server is not None:
            self.server.close()
            await self.server.wait_closed()
            self.server = None

    # -- the opening handshake --------------------------------------------------------------
    async def _admit(self, conn: ServerConnection, request: Request) -> Response | None:
        want = mission_of(request.path)
        route = "/foxglove" if want is None else f"/missions/{want or '-'}/foxglove"
        who = self.guard.admit({"method": "GET", "path": route}, handshake_headers(request))
        if isinstance(who, Denial):
            return _refuse(conn, who.status, who.message, who.headers)
        if want is False:
            return _refuse(conn, 404, "no such path: connect to / or /missions/{id}")
        mgr = getattr(self.app.state, "missions", None)
        if mgr is None:
            why = getattr(self.app.state, "missions_error", None) or "starting or stopping"
            return _refuse(conn, 503, f"live missions are unavailable: {why}")
        if isinstance(want, str) and await mgr.get(want) is None:
            return _refuse(conn, 404, f"no mission {want!r}")
        if self.clients >= MAX_CLIENTS:
            return _refuse(conn, 503, f"{self.clients} Foxglove clients connected (the cap)")
        conn.username = who.name if who is not None else "anonymous"
        return None

    # -- one connection ---------------------------------------------------------------------
    async def _handle(self, ws: ServerConnection) -> None:
        self.clients += 1
        sess = Session(ws)
        want = mission_of(ws.request.path if ws.request is not None else "/")
        log.info("foxglove client", extra={"who": ws.username, "mission": want})
        try:
            info = {"op": "serverInfo", "name": "mrcussp", "capabilities": [],
                    "metadata": {"mission": want or ""}, "sessionId": self.session_id}  # fmt: skip
            await ws.send(json.dumps(info))
            feed = asyncio.create_task(self._feed(sess, want if isinstance(want, str) else None))
            try:
                async for text in ws:
                    if isinstance(text, str):
                        await sess.on_text(text)
                    else:
                        await ws.send(_status(1, "this server takes no client messages"))
            finally:
                feed.cancel()
                with contextlib.suppress(asyncio.CancelledError, ConnectionClosed):
                    await feed
        except ConnectionClosed:
            pass
        finally:
            self.clients -= 1

    async def _feed(self, sess: Session, want: str | None) -> None:
        """Missions to the client until it goes; a failure here ends the connection
        (1011, logged), never silently."""
        shown: set[str] = set()
        try:
            while True:
                m = await self._next(sess, want, shown)
                shown.add(m.id)
                await self._stream(sess, m)
                if want is not None:
                    await sess.ws.send(_status(0, f"mission {m.id} has ended"))
                    return
        except ConnectionClosed:
            return
        except Exception:
            log.exception("foxglove stream failed", extra={"mission": want})
            await sess.ws.close(1011, "internal error")

    async def _next(self, sess: Session, want: str | None, shown: set[str]) -> Any:
        """The mission to show next: ``want``, or the newest unfinished one not shown yet."""
        told = False
        while True:
            mgr = getattr(self.app.state, "missions", None)
            if mgr is not None:
                if want is not None:
                    m = await mgr.get(want)
                    if m is not None:
                        return m
                else:
                    live = [m for m in mgr.missions.values() if m.id not in shown]
                    live = [m for m in live if not m.finished]
                    if live:
                        return live[-1]
            if not told:
                told = True
                await sess.ws.send(_status(0, "waiting for a live mission"))
            await asyncio.sleep(WAIT_POLL)

    async def _stream(self, sess: Session, m: Any) -> None:
        scene = MissionScene(m.dom, list(m.st.robots))
        await sess.advertise(scene.channels())
        now = time.time_ns()
        await sess.publish([*scene.opening(now), scene.belief_at(0, now)])
        with contextlib.suppress(TimeoutError):  # the history, once the client has chosen
            await asyncio.wait_for(sess.subscribed.wait(), SUBSCRIBE_WAIT)
        try:
            reader = m.log.open_reader(0)
        except TooManyStreams as exc:
            await sess.ws.send(_status(2, str(exc)))
            return
        async for kind, data in _events(m.log.stream(reader, lambda: m.finished)):
            now = time.time_ns()
            if kind == "pose":
                try:
                    at = ((float(data["x"]), float(data["y"])), grid_yaw(float(data["heading"])))
                    await sess.publish(scene.robots_at(now, {str(data["robot"]): at}))
                except (KeyError, TypeError, ValueError):
                    continue
            elif kind != "keepalive":
                msgs = scene.event(kind, data, now)
                if kind == "belief":
                    msgs.append(scene.belief_at(step_of(data), now))
                await sess.publish(msgs)


async def _events(chunks: AsyncIterator[bytes]) -> AsyncIterator[tuple[str, dict[str, Any]]]:
    async for chunk in chunks:
        for ev in parse_sse(chunk):
            yield ev


def _refuse(
    conn: ServerConnection, status: int, message: str, headers: Sequence[tuple[str, str]] = ()
) -> Response:
    resp = conn.respond(status, message + "\n")
    for k, v in headers:
        resp.headers[k] = v
    return resp


# -- the app's lifespan ---------------------------------------------------------------------
async def open_foxglove(app: FastAPI) -> FoxgloveLive | None:
    """Start the server of ``settings.foxglove`` (``None`` when it is off); TLS when the app
    carries ``state.tls_files`` (``mrcussp serve --ssl-certfile/--ssl-keyfile``)."""
    settings = app.state.settings
    bind = settings.foxglove_bind
    if bind is None:
        return None
    tls = None
    files = getattr(app.state, "tls_files", None)
    if files:
        tls = ssl.create_default_context(ssl.Purpose.CLIENT_AUTH)
        tls.load_cert_chain(files[0], files[1])
    live = FoxgloveLive(app, app.state.guard, *bind)
    try:
        await live.start(tls)
    except OSError as exc:
        raise RuntimeError(
            f"the Foxglove server cannot listen on {bind[0]}:{bind[1]}: {exc.strerror or exc}"
        ) from None
    return live


__all__ = ["FoxgloveLive", "open_foxglove", "parse_sse"]
