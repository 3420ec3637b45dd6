"""A mission's event log and its server-sent-event readers, with bounded memory.

Persisted events (plans, observations, belief updates, losses, status changes...) carry a
sequence number, are written to the store and kept in the log; a reader replays them from
its ``Last-Event-ID`` and then follows the log itself, by sequence number, so a slow reader
never holds a copy of them. Live-only events (``pose``) are never persisted: each reader
keeps the latest one per robot and drops the older, so a reader's memory is bounded by the
robot count whatever its speed. Every event is encoded as a server-sent-event frame once,
whatever the number of readers. Readers are capped per mission and across the service
(:class:`StreamLimits`); one more raises :class:`TooManyStreams`.
"""

from __future__ import annotations

import asyncio
import bisect
import json
import random
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

from schemas.missions import TERMINAL

#: one event as streamed and persisted: ``{"type", "data"[, "seq"]}`` (JSON data)
Event = dict[str, Any]

KEEPALIVE = 10.0  #: seconds of silence after which a reader gets a keepalive event
MIN_INTERVAL = 0.25  #: seconds between two looks of one reader at the log (at least)
#: looks per second of every reader of the service together, at most: past
#: ``WRITE_RATE * MIN_INTERVAL`` readers each looks less often (1,000 readers: every 0.5 s),
#: so that their writes cannot crowd the event loop (each pose is still the latest)
WRITE_RATE = 2000.0


class TooManyStreams(Exception):
    """The cap on event-stream readers is reached (per mission or in total)."""


class EventSink(Protocol):
    def event_nowait(self, mission: str, seq: int, kind: str, data: dict[str, Any]) -> None: ...


@dataclass
class StreamLimits:
    """Reader caps shared by every mission of one manager."""

    per_mission: int = 1024
    total: int = 4096
    open: int = 0


@dataclass(eq=False)
class Reader:
    """One event-stream client: where it is in the log, and its latest pose per robot."""

    last: int
    poses: dict[str, bytes] = field(default_factory=dict)  #: robot -> its latest frame
    closed: bool = False


class EventLog:
    def __init__(
        self,
        mission: str,
        store: EventSink,
        limits: StreamLimits,
        events: list[Event] | None = None,
        seq: int = 0,
    ) -> None:
        self.mission = mission
        self.store = store
        self.limits = limits
        self.events: list[Event] = list(events or [])
        self.seq = max([seq] + [int(e["seq"]) for e in self.events])
        self.readers: set[Reader] = set()
        self._frames: dict[int, bytes] = {}  #: seq -> the persisted event's frame

    def emit(self, kind: str, data: dict[str, Any], persist: bool = True) -> None:
        """Append (``persist``) or broadcast (live-only, keyed by ``data["robot"]``)."""
        if persist:
            self.seq += 1
            self.events.append({"type": kind, "data": data, "seq": self.seq})
            self.store.event_nowait(self.mission, self.seq, kind, data)
            return
        fr = frame({"type": kind, "data": data})
        who = str(data.get("robot", ""))
        for rd in self.readers:
            rd.poses[who] = fr

    def open_reader(self, after: int) -> Reader:
        """A new reader after sequence number ``after``; raises :class:`TooManyStreams`."""
        self.check_capacity()
        rd = Reader(last=after)
        self.readers.add(rd)
        self.limits.open += 1
        return rd

    def check_capacity(self) -> None:
        """Raise :class:`TooManyStreams` when one more reader would pass a cap."""
        if len(self.readers) >= self.limits.per_mission:
            raise TooManyStreams(
                f"{len(self.readers)} readers of mission {self.mission!r} already"
                f" (the cap is {self.limits.per_mission})"
            )
        if self.limits.open >= self.limits.total:
            raise TooManyStreams(f"{self.limits.open} event streams open (the cap)")

    def close_reader(self, rd: Reader) -> None:
        if rd in self.readers:
            self.readers.discard(rd)
            self.limits.open -= 1

    def close_all(self) -> None:
        """End every stream (the service is stopping)."""
        for rd in self.readers:
            rd.closed = True

    def _after(self, last: int) -> list[Event]:
        i = bisect.bisect_right(self.events, last, key=lambda e: int(e["seq"]))
        return self.events[i:]

    def _frame(self, ev: Event) -> bytes:
        seq = int(ev["seq"])
        fr = self._frames.get(seq)
        if fr is None:
            fr = self._frames[seq] = frame(ev)
        return fr

    async def stream(self, rd: Reader, finished: Callable[[], bool]) -> AsyncIterator[bytes]:
        """Server-sent-event chunks: the persisted events after the reader's position, then
        live ones, until a final ``status`` event (``finished()``: the mission has ended).

        After the first chunk (at once) a reader looks at the log every
        :data:`MIN_INTERVAL` seconds (longer with many readers: :data:`WRITE_RATE`), at a
        phase of its own, and writes what came meanwhile
        in one chunk; poses that arrive in between replace each other. Nothing wakes all
        readers at once, so 1,000 of them cost a steady trickle of small writes, not a burst
        per event; a reader costs the same however many poses are sent."""
        try:
            first, quiet = True, 0.0
            while True:
                chunk: list[bytes] = []
                for ev in self._after(rd.last):
                    rd.last = int(ev["seq"])
                    chunk.append(self._frame(ev))
                    if ev["type"] == "status" and _final(ev):
                        yield b"".join(chunk)
                        return
                if finished() or rd.closed:
                    if chunk:
                        yield b"".join(chunk)
                    return
                poses, rd.poses = rd.poses, {}
                chunk.extend(poses.values())
                if chunk:
                    quiet = 0.0
                    yield b"".join(chunk)
                elif quiet >= KEEPALIVE:
                    quiet = 0.0
                    yield frame({"type": "keepalive", "data": {}})
                every = max(MIN_INTERVAL, self.limits.open / WRITE_RATE)
                pause = random.uniform(0.0, every) if first else every
                first = False
                quiet += pause
                await asyncio.sleep(pause)
        finally:
            self.close_reader(rd)


def frame(ev: Event) -> bytes:
    """One server-sent event: ``id:`` (persisted ones), ``event:`` and ``data:`` lines."""
    head = f"id: {ev['seq']}\n" if "seq" in ev else ""
    return f"{head}event: {ev['type']}\ndata: {json.dumps(ev['data'])}\n\n".encode()


def _final(ev: Event) -> bool:
    return ev["data"].get("status") in TERMINAL
