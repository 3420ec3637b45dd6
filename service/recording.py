"""A mission as an MCAP recording with Foxglove schemas (for the Foxglove app).

:func:`record_mission` turns a mission replay (``GET /missions/{id}/replay``, the JSON
``mrcussp demo`` writes) into the bytes of one MCAP file. Topics, schemas and coordinates are
those of :mod:`service.foxglove_scene` (the live stream, :mod:`service.foxglove_live`, has the
same): frame ``arena``, metres on the Robotarium's arena. Step ``t`` of the mission is logged
at ``start + t * step_seconds``: its events (each a ``/events`` line, and ``/landmarks`` at an
observation, ``/plans`` at a plan), then every robot's pose (``/robots/<id>/pose``,
``/robots``, ``/robots/poses``), then ``/belief``.

Messages of one topic have non-decreasing log times; the summary section indexes them.
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence
from typing import Any

from mcap.writer import CompressionType, Writer

from planner.domain import Domain
from service.foxglove_scene import Message, MissionScene, step_of

MCAP = "application/x-mcap"  #: media type of a recording
LIBRARY = "mrcussp recording 1"


class RecordingError(ValueError):
    """The replay cannot be recorded (the message says why)."""


class _Mcap:
    """An MCAP writer with one channel per topic, registered on first use."""

    def __init__(self, out: io.BytesIO) -> None:
        self.w = Writer(out, compression=CompressionType.ZSTD)
        self.w.start(profile="", library=LIBRARY)
        self.schemas: dict[str, int] = {}
        self.channels: dict[str, int] = {}
        self.seq: dict[str, int] = {}

    def write(self, msgs: Sequence[Message]) -> None:
        for m in msgs:
            c = m.channel
            if c.topic not in self.channels:
                if c.schema_name not in self.schemas:
                    self.schemas[c.schema_name] = self.w.register_schema(
                        c.schema_name, c.schema_encoding, c.schema
                    )
                self.channels[c.topic] = self.w.register_channel(
                    c.topic, c.message_encoding, self.schemas[c.schema_name]
                )
            n = self.seq.get(c.topic, 0)
            self.seq[c.topic] = n + 1
            self.w.add_message(
                self.channels[c.topic], log_time=m.t_ns, data=m.data, publish_time=m.t_ns,
                sequence=n,
            )  # fmt: skip


def _headings(paths: Sequence[Sequence[tuple[int, int]]]) -> list[list[float]]:
    """Yaw per robot and step: the direction of the last move (0 before any)."""
    out = []
    for p in paths:
        yaw, ys = 0.0, []
        for a, b in zip([p[0], *p], p, strict=False):
            if a != b:
                yaw = math.atan2(-(b[1] - a[1]), b[0] - a[0])  # rows grow downwards
            ys.append(yaw)
        out.append(ys)
    return out


def _cells(raw: Any, robot: str) -> list[tuple[int, int]]:
    try:
        cells = [(int(c[0]), int(c[1])) for c in raw]
    except (TypeError, ValueError, IndexError, KeyError):
        raise RecordingError(f"trajectory of {robot!r} is not a list of [x, y] cells") from None
    if not cells:
        raise RecordingError(f"trajectory of {robot!r} is empty")
    return cells


def record_mission(
    replay: Mapping[str, Any],
    domain: Domain,
    *,
    step_seconds: float = 1.0,
    start_ns: int | None = None,
) -> bytes:
    """The MCAP bytes of a mission replay (``format: mrcussp-mission-replay``) on ``domain``.

    ``start_ns`` (default: the mission's ``created`` time) is step 0's log time."""
    if replay.get("format") != "mrcussp-mission-replay":
        raise RecordingError("not a mission replay (its 'format' is not mrcussp-mission-replay)")
    if not step_seconds > 0:
        raise RecordingError(f"step_seconds must be positive, got {step_seconds}")
    trajs = replay.get("trajectories")
    if not isinstance(trajs, dict) or not trajs:
        raise RecordingError("the replay has no trajectories")
    info = replay.get("mission") or {}
    robots = list(trajs)
    paths = [_cells(trajs[r], r) for r in robots]
    size = (domain.grid.width, domain.grid.height)
    for r, p in zip(robots, paths, strict=True):
        bad = [c for c in p if not domain.grid.in_bounds(c)]
        if bad:
            raise RecordingError(f"robot {r!r} leaves the {size[0]}x{size[1]} grid at {bad[0]}")
    events = [e for e in replay.get("events", []) if isinstance(e, dict) and "type" in e]
    if start_ns is None:
        start_ns = int(float(info.get("created", 0.0)) * 1e9)
    horizon = max(len(p) for p in paths)
    last_event = max((step_of(e.get("data", {})) for e in events), default=0)

    def at(step: int) -> int:
        return start_ns + int(round(step * step_seconds * 1e9))

    out = io.BytesIO()
    mc = _Mcap(out)
    mc.w.add_metadata(
        "mission",
        {
            k: str(info.get(k))
            for k in ("id", "domain", "status", "true_context", "inferred_context")
        }
        | {"robots": ",".join(robots), "step_seconds": str(step_seconds)},
    )
    scene = MissionScene(domain, robots)
    mc.write(scene.opening(at(0)))
    by_step: dict[int, list[dict[str, Any]]] = {}
    for e in events:
        by_step.setdefault(step_of(e.get("data", {})), []).append(e)
    yaws = _headings(paths)
    for t in range(max(horizon, last_event + 1)):
        now = at(t)
        for e in by_step.get(t, []):
            mc.write(scene.event(str(e["type"]), e.get("data", {}), now))
        cells = {}
        for k, (r, p) in enumerate(zip(robots, paths, strict=True)):
            i = min(t, len(p) - 1)
            cells[r] = (p[i], yaws[k][i])
        mc.write(scene.robots_at(now, cells))
        mc.write([scene.belief_at(t, now)])
    mc.w.finish()
    return out.getvalue()
