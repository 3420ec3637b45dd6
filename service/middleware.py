"""Pure ASGI middleware: request id, body-size limit, access log and HTTP metrics."""

from __future__ import annotations

import json
import logging
import re
import time
import uuid
from typing import Any

from service.logs import request_id
from service.metrics import Registry

log = logging.getLogger("service.access")
_RID = re.compile(r"^[A-Za-z0-9._\-]{1,64}$")

Scope = dict[str, Any]
Message = dict[str, Any]


class RequestContext:
    def __init__(self, app: Any, metrics: Registry, max_body_bytes: int) -> None:
        self.app = app
        self.metrics = metrics
        self.max_body = max_body_bytes

    async def __call__(self, scope: Scope, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
        given = headers.get("x-request-id", "")
        rid = given if _RID.match(given) else uuid.uuid4().hex
        token = request_id.set(rid)
        t0 = time.perf_counter()
        status = {"code": 500}

        async def send_with_id(message: Message) -> None:
            if message["type"] == "http.response.start":
                status["code"] = message["status"]
                message.setdefault("headers", [])
                message["headers"] = [*message["headers"], (b"x-request-id", rid.encode())]
            await send(message)

        try:
            replay = await self._read_body(scope, receive, send_with_id, headers)
            if replay is not None:
                await self.app(scope, replay, send_with_id)
        finally:
            route = scope.get("route")
            path = getattr(route, "path", None) or "unmatched"
            dt = time.perf_counter() - t0
            self.metrics.requests.inc(
                route=path, method=scope["method"], status=str(status["code"])
            )
            self.metrics.latency.observe(dt, route=path)
            log.info(
                "request",
                extra={
                    "method": scope["method"],
                    "path": scope["path"],
                    "route": path,
                    "status": status["code"],
                    "ms": round(dt * 1000, 3),
                },
            )
            request_id.reset(token)

    async def _read_body(
        self, scope: Scope, receive: Any, send: Any, headers: dict[str, str]
    ) -> Any:
        """A ``receive`` that replays the whole body, or None after answering 422 (too large)."""
        if scope["method"] in ("GET", "HEAD", "OPTIONS", "DELETE"):
            return receive
        declared = headers.get("content-length")
        if declared is not None and declared.isdigit() and int(declared) > self.max_body:
            await self._too_large(send, f"request body is {declared} bytes")
            return None
        chunks: list[bytes] = []
        size = 0
        more = True
        while more:
            msg = await receive()
            if msg["type"] != "http.request":  # client went away
                return None
            body = msg.get("body", b"")
            size += len(body)
            if size > self.max_body:
                await self._too_large(send, f"request body exceeds {self.max_body} bytes")
                return None
            chunks.append(body)
            more = msg.get("more_body", False)
        done = False

        async def replay() -> Message:
            nonlocal done
            if not done:
                done = True
                return {"type": "http.request", "body": b"".join(chunks), "more_body": False}
            return await receive()

        return replay

    async def _too_large(self, send: Any, what: str) -> None:
        reason = f"{what}; this server accepts at most {self.max_body} bytes"
        body = json.dumps(
            {
                "error": "invalid_request",
                "message": f"body: {reason}",
                "details": [{"field": "body", "reason": reason}],
                "request_id": request_id.get(),
            }
        ).encode()
        await send(
            {
                "type": "http.response.start",
                "status": 422,
                "headers": [
                    (b"content-type", b"application/json"),
                    (b"content-length", str(len(body)).encode()),
                    (b"connection", b"close"),
                ],
            }
        )
        await send({"type": "http.response.body", "body": body})
