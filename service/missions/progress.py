"""Anytime stage-2 progress across the process boundary, without blocking the event loop.

The solve runs in a ``spawn`` worker (:mod:`service.pool`); its progress reaches the mission
over a Unix datagram socket that lives as long as one solve:

- the event loop side (:func:`progress_channel`) binds the socket in a private temporary
  directory and reads it from the loop's selector (``add_reader``, non-blocking ``recv``):
  no thread, no blocking read; each point is handed to a callback at once (the mission's
  ``progress`` event), and what is left when the solve returns is drained before closing;
- the worker side (:class:`service.missions_worker.ProgressSender`) sends one small JSON
  datagram per improvement on a *non-blocking* socket, at most ``MAX_EVENTS`` per solve and
  at most one per ``MIN_INTERVAL`` seconds (the first plan always), and drops a point when
  the socket's buffer is full: the solve never waits for the event loop.

Memory is bounded on both sides: the kernel's socket buffer holds the points in flight and
a solve sends at most ``MAX_EVENTS``. A dropped point loses nothing that matters: the
points are monotone (best total never worsens, the bound never drops), and the final plan
event carries the final total, bound and gap.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import shutil
import socket
import tempfile
from collections.abc import AsyncIterator, Callable
from typing import Any

#: the largest datagram read (one point is a few hundred bytes)
MAX_DATAGRAM = 4096

Point = dict[str, Any]


@contextlib.asynccontextmanager
async def progress_channel(on_point: Callable[[Point], None]) -> AsyncIterator[str | None]:
    """Bind a channel for one solve; yields its address (``None`` where Unix sockets are
    not available: the solve then runs without live progress) and removes it on exit."""
    if not hasattr(socket, "AF_UNIX"):
        yield None
        return
    loop = asyncio.get_running_loop()
    tmp = tempfile.mkdtemp(prefix="mrcussp-progress-")
    path = os.path.join(tmp, "s")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    try:
        sock.bind(path)
        sock.setblocking(False)
        loop.add_reader(sock.fileno(), _drain, sock, on_point)
        try:
            yield path
        finally:
            loop.remove_reader(sock.fileno())
            _drain(sock, on_point)  # what the solve sent before it returned
    finally:
        sock.close()
        shutil.rmtree(tmp, ignore_errors=True)


def _drain(sock: socket.socket, on_point: Callable[[Point], None]) -> None:
    """Every datagram waiting on ``sock``, in order (never blocks)."""
    while True:
        try:
            data = sock.recv(MAX_DATAGRAM)
        except OSError:  # BlockingIOError: nothing left
            return
        try:
            pt = json.loads(data)
        except ValueError:
            continue
        if isinstance(pt, dict):
            on_point(pt)
