"""A mission as Foxglove messages: the one mapping of topics and schemas, shared by the MCAP
recording (:mod:`service.recording`) and the live WebSocket stream
(:mod:`service.foxglove_live`).

Coordinates are metres on the Robotarium's arena (:mod:`planner.arena`: 0.2 m cells, origin
at the arena's centre, frame ``arena``); yaw is counter-clockwise from +x in that frame.

Topics (schema; when)
---------------------
* ``/map`` (``foxglove.Grid``; once): one cell per grid cell, fields ``blocked`` and one
  ``float32`` field per objective's cost layer (pick the colour field in the 3D panel).
* ``/landmarks`` (``foxglove.SceneUpdate``; once, then at each observation): each landmark's
  slots as flat cubes and its name; an observed landmark turns green.
* ``/robots`` (``foxglove.SceneUpdate``; at each pose): a disc and a label per robot.
* ``/robots/poses`` (``foxglove.PosesInFrame``; at each pose): all robots, in robot order.
* ``/robots/<id>/pose`` (``foxglove.PoseInFrame``; at each pose): one robot (plottable).
* ``/plans`` (``foxglove.SceneUpdate``; at each plan): every robot's planned path as a line.
* ``/belief`` (JSON; at each step of a recording, at each belief update live):
  ``{"step", "entropy", "<context>": probability, ...}``, plottable as ``/belief.<context>``
  and ``/belief.entropy``.
* ``/events`` (``foxglove.Log``; each event): every persisted mission event, one log line.

:class:`MissionScene` holds what a mission shows (observed landmarks, belief, each robot's
last pose) and turns its inputs (events, poses) into :class:`Message` values: a topic's
:class:`ChannelSpec` (schema and encodings, as MCAP and the WebSocket protocol both name
them) and the encoded bytes.
"""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from foxglove import messages as fm

from planner.arena import CELL_M, to_arena
from planner.domain import Domain

FRAME = "arena"
BELIEF_SCHEMA = {
    "title": "mrcussp.Belief",
    "type": "object",
    "properties": {
        "step": {"type": "integer"},
        "entropy": {"type": "integer", "description": "H(b): contexts with b(c) > 0, minus 1"},
    },
    "additionalProperties": {"type": "number", "description": "b(context)"},
}
WARN = {"robot_lost", "deviation", "sense_skipped", "undetermined", "speculation_dropped"}
PALETTE = [(0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16),
           (0.58, 0.4, 0.74), (0.55, 0.34, 0.29), (0.89, 0.47, 0.76), (0.5, 0.5, 0.5),
           (0.74, 0.74, 0.13), (0.09, 0.75, 0.81)]  # fmt: skip


@dataclass(frozen=True)
class ChannelSpec:
    """One topic's schema and encodings (``protobuf``/``protobuf`` or ``jsonschema``/``json``)."""

    topic: str
    schema_name: str
    schema_encoding: str
    schema: bytes
    message_encoding: str


@dataclass(frozen=True)
class Message:
    """One encoded message on one topic, at log time ``t_ns``."""

    channel: ChannelSpec
    data: bytes
    t_ns: int


def proto_spec(topic: str, kind: Any) -> ChannelSpec:
    """The channel of a Foxglove SDK message type (protobuf, the schema the SDK carries)."""
    s = kind.get_schema()
    return ChannelSpec(topic, s.name, s.encoding, s.data, "protobuf")


def json_spec(topic: str, schema: dict[str, Any]) -> ChannelSpec:
    return ChannelSpec(topic, schema["title"], "jsonschema", json.dumps(schema).encode(), "json")


def proto(topic: str, msg: Any, t_ns: int) -> Message:
    return Message(proto_spec(topic, type(msg)), msg.encode(), t_ns)


def as_json(topic: str, schema: dict[str, Any], msg: dict[str, Any], t_ns: int) -> Message:
    return Message(json_spec(topic, schema), json.dumps(msg).encode(), t_ns)


def count_entropy(belief: Mapping[str, float]) -> int:
    """The paper's H(b): contexts with b(c) > 0, minus 1 (as the service reports it)."""
    return sum(1 for p in belief.values() if p > 0.0) - 1


def step_of(data: Mapping[str, Any]) -> int:
    """The step an event happened at (``step``, else ``start_step``, else 0)."""
    for k in ("step", "start_step"):
        if isinstance(data.get(k), int):
            return int(data[k])
    return 0


class MissionScene:
    """What one mission shows in Foxglove, updated by its events and its robots' poses.

    >>> from planner.builtin import resolve_domain
    >>> sc = MissionScene(resolve_domain("salp-hardware"), ["r1"])
    >>> [m.channel.topic for m in sc.opening(0)]
    ['/map', '/landmarks']
    >>> [m.channel.topic for m in sc.robots_at(0, {"r1": ((0.0, 0.0), 0.0)})]
    ['/robots/r1/pose', '/robots', '/robots/poses']
    """

    def __init__(self, domain: Domain, robots: Sequence[str]) -> None:
        self.domain = domain
        self.robots = list(robots)
        self.size = (domain.grid.width, domain.grid.height)
        self.observed: set[str] = set()
        self.belief = dict(zip(domain.context_names, domain.prior.probs, strict=True))
        self.entropy = count_entropy(self.belief)
        self.where: dict[str, tuple[float, float, float]] = {}  #: robot -> arena x, y, yaw

    def channels(self) -> list[ChannelSpec]:
        """Every topic this mission can have (the table above), in the order listed."""
        return [
            proto_spec("/map", fm.Grid),
            proto_spec("/landmarks", fm.SceneUpdate),
            proto_spec("/robots", fm.SceneUpdate),
            proto_spec("/robots/poses", fm.PosesInFrame),
            *(proto_spec(f"/robots/{r}/pose", fm.PoseInFrame) for r in self.robots),
            proto_spec("/plans", fm.SceneUpdate),
            json_spec("/belief", BELIEF_SCHEMA),
            proto_spec("/events", fm.Log),
        ]

    def opening(self, t_ns: int) -> list[Message]:
        """The map and the landmarks (nothing observed yet)."""
        return [
            proto("/map", _grid(self.domain, t_ns), t_ns),
            proto("/landmarks", _landmarks(self.domain, self.observed, t_ns), t_ns),
        ]

    def event(self, kind: str, data: Mapping[str, Any], t_ns: int) -> list[Message]:
        """A persisted mission event: its log line, then what it changes (belief,
        landmarks, plans)."""
        level, line = _log_line(kind, data)
        out = [proto("/events", fm.Log(timestamp=_stamp(t_ns), level=level, message=line,
                                        name="mission"), t_ns)]  # fmt: skip
        if kind == "belief" and isinstance(data.get("belief"), dict):
            told_b = data["belief"]
            self.belief = {c: float(told_b.get(c, 0.0)) for c in self.domain.context_names}
            told = data.get("entropy")
            self.entropy = told if isinstance(told, int) else count_entropy(self.belief)
        elif kind == "observation" and data.get("landmark"):
            self.observed.add(str(data["landmark"]))
            out.append(proto("/landmarks", _landmarks(self.domain, self.observed, t_ns), t_ns))
        elif kind == "plan" and isinstance(data.get("paths"), dict):
            out.append(proto("/plans", _plans(self.size, self.robots, data["paths"], t_ns), t_ns))
        return out

    def robots_at(
        self, t_ns: int, cells: Mapping[str, tuple[tuple[float, float], float]]
    ) -> list[Message]:
        """New poses: ``robot -> ((col, row) in cells, may be fractional; yaw in the arena
        frame)``. One pose message per robot given, then every known robot's disc and the
        poses of all of them (in robot order)."""
        out = []
        for r in self.robots:
            if r not in cells:
                continue
            (col, row), yaw = cells[r]
            x, y = to_arena(self.size, (col, row))
            self.where[r] = (x, y, yaw)
            out.append(proto(f"/robots/{r}/pose", fm.PoseInFrame(timestamp=_stamp(t_ns),
                             frame_id=FRAME, pose=_pose(x, y, yaw)), t_ns))  # fmt: skip
        known = [(k, r) for k, r in enumerate(self.robots) if r in self.where]
        ents = [_robot(r, k, *self.where[r], t_ns) for k, r in known]
        poses = [_pose(*self.where[r]) for _, r in known]
        out.append(proto("/robots", fm.SceneUpdate(entities=ents), t_ns))
        out.append(proto("/robots/poses", fm.PosesInFrame(timestamp=_stamp(t_ns), frame_id=FRAME,
                                                          poses=poses), t_ns))  # fmt: skip
        return out

    def belief_at(self, step: int, t_ns: int) -> Message:
        """The current belief and entropy, as of ``step``."""
        body = {"step": step, "entropy": self.entropy, **self.belief}
        return as_json("/belief", BELIEF_SCHEMA, body, t_ns)


def grid_yaw(heading: float) -> float:
    """Arena yaw of a heading measured in grid coordinates (rows grow downwards)."""
    return -heading


def _stamp(t_ns: int) -> fm.Timestamp:
    return fm.Timestamp(t_ns // 1_000_000_000, t_ns % 1_000_000_000)


def _pose(x: float, y: float, yaw: float = 0.0, z: float = 0.0) -> fm.Pose:
    q = fm.Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))
    return fm.Pose(position=fm.Vector3(x=x, y=y, z=z), orientation=q)


def _color(rgb: Sequence[float], a: float = 1.0) -> fm.Color:
    return fm.Color(r=rgb[0], g=rgb[1], b=rgb[2], a=a)


def _log_line(kind: str, data: Mapping[str, Any]) -> tuple[Any, str]:
    level = fm.LogLevel.Warning if kind in WARN else fm.LogLevel.Info
    if kind == "status" and data.get("status") in ("failed", "cancelled"):
        level = fm.LogLevel.Error
    body = {k: v for k, v in data.items() if k != "paths"}
    return level, f"{kind}: {json.dumps(body, sort_keys=True)}"


def _grid(domain: Domain, t_ns: int) -> fm.Grid:
    """Rows from the arena's bottom (map row H-1) up, as foxglove.Grid lays them out."""
    g = domain.grid
    size = (g.width, g.height)
    names = ["blocked", *domain.costs.names]
    fields = [
        fm.PackedElementField(name=n, offset=4 * k, type=fm.PackedElementFieldNumericType.Float32)
        for k, n in enumerate(names)
    ]
    layers = [o.layer for o in domain.costs.objectives]
    buf = bytearray()
    for row in range(g.height - 1, -1, -1):
        for col in range(g.width):
            vals = [0.0 if g.is_free((col, row)) else 1.0]
            vals += [float(layer[row, col]) for layer in layers]
            buf += struct.pack(f"<{len(vals)}f", *vals)
    x0, y0 = to_arena(size, (-0.5, g.height - 0.5))
    return fm.Grid(
        timestamp=_stamp(t_ns),
        frame_id=FRAME,
        pose=_pose(x0, y0),
        column_count=g.width,
        cell_size=fm.Vector2(x=CELL_M, y=CELL_M),
        row_stride=4 * len(names) * g.width,
        cell_stride=4 * len(names),
        fields=fields,
        data=bytes(buf),
    )


def _landmarks(domain: Domain, observed: set[str], t_ns: int) -> fm.SceneUpdate:
    size = (domain.grid.width, domain.grid.height)
    ents = []
    for lm in domain.landmarks:
        rgb = (0.17, 0.63, 0.17) if lm.name in observed else (1.0, 0.5, 0.05)
        cubes = [
            fm.CubePrimitive(
                pose=_pose(*to_arena(size, s), z=0.005),
                size=fm.Vector3(x=0.9 * CELL_M, y=0.9 * CELL_M, z=0.01),
                color=_color(rgb, 0.6),
            )
            for s in lm.slots
        ]
        x, y = to_arena(size, lm.slots[0])
        text = fm.TextPrimitive(
            pose=_pose(x, y + 0.12, z=0.05),
            billboard=True,
            font_size=14.0,
            scale_invariant=True,
            color=_color(rgb),
            text=lm.name + (" (observed)" if lm.name in observed else ""),
        )
        ents.append(
            fm.SceneEntity(
                timestamp=_stamp(t_ns),
                frame_id=FRAME,
                id=f"landmark/{lm.name}",
                cubes=cubes,
                texts=[text],
                metadata=[fm.KeyValuePair(key="team_size", value=str(len(lm.slots)))],
            )
        )
    return fm.SceneUpdate(entities=ents)


def _robot(r: str, k: int, x: float, y: float, yaw: float, now: int) -> fm.SceneEntity:
    rgb = PALETTE[k % len(PALETTE)]
    disc = fm.CylinderPrimitive(
        pose=_pose(x, y, yaw, z=0.035),
        size=fm.Vector3(x=0.11, y=0.11, z=0.07),
        bottom_scale=1.0,
        top_scale=1.0,
        color=_color(rgb),
    )
    nose = fm.ArrowPrimitive(
        pose=_pose(x, y, yaw, z=0.08),
        shaft_length=0.06,
        shaft_diameter=0.015,
        head_length=0.03,
        head_diameter=0.035,
        color=_color((0.1, 0.1, 0.1)),
    )
    label = fm.TextPrimitive(
        pose=_pose(x, y, z=0.15),
        billboard=True,
        font_size=14.0,
        scale_invariant=True,
        color=_color(rgb),
        text=r,
    )
    return fm.SceneEntity(
        timestamp=_stamp(now),
        frame_id=FRAME,
        id=f"robot/{r}",
        cylinders=[disc],
        arrows=[nose],
        texts=[label],
    )


def _plans(
    size: tuple[int, int], robots: Iterable[str], paths: Mapping[str, Any], now: int
) -> fm.SceneUpdate:
    ents = []
    for k, r in enumerate(robots):
        cells = paths.get(r)
        if not cells:
            continue
        pts = [fm.Point3(x=a, y=b, z=0.02) for a, b in (to_arena(size, c) for c in cells)]
        line = fm.LinePrimitive(
            type=fm.LinePrimitiveLineType.LineStrip,
            pose=_pose(0.0, 0.0),
            thickness=0.02,
            points=pts,
            color=_color(PALETTE[k % len(PALETTE)], 0.8),
        )
        ents.append(fm.SceneEntity(timestamp=_stamp(now), frame_id=FRAME, id=f"plan/{r}",
                                   lines=[line]))  # fmt: skip
    return fm.SceneUpdate(entities=ents)
