"""One simulated GTernal robot: a zenoh client of the service (the hub).

The agent holds a continuous pose ``(x, y, heading)`` (cell centres are integer
coordinates, heading in radians, 0 = +x), follows the grid plan the service assigns by
driving cell to cell at ``speed`` cells per second, with the domain's seeded slip
(:class:`robot_agent.world.World`), and publishes its pose at ``rate`` Hz. It announces a
liveliness token, reports its plan progress (:class:`schemas.missions.AgentStatus`) on
every change and at 2 Hz, and when the service asks its team to sense at a landmark it
answers with its own raw reading (:meth:`robot_agent.world.World.read`: the world's joint
observation, or under noise a reading drawn from the landmark's model with the robot's own
seeded stream), but only if it stands on one of its slots.

Every plan is checked before it is followed (:func:`robot_agent.session.plan_problem`):
one that names another mission or robot, does not start where the robot is, leaves the
map, enters a blocked cell or moves more than one cell in a step is refused: the robot
keeps its current plan and reports the refusal in its status (``refused``). With
``credential`` the agent logs in to the hub (user-password; issued with the mission) and
with ``tls`` it uses mutual TLS.

A robot that slips off its plan stops where it is, reports ``deviated`` and waits for a new
plan. Slips are collision-safe: the agent also receives the mission's
:class:`schemas.missions.JointPlan` (every robot's path) and slips only where
:class:`robot_agent.world.SlipGuard` allows; without the joint plan of its plan it does not
slip. Plans are applied in ``plan_id`` order; a new plan that arrives while the robot is
between two cells starts when it reaches the next cell. An agent that was stopped (e.g.
SIGSTOP) for longer than ``STALL`` seconds abandons the plan it was on: it stays on its
cell, reports ``deviated`` and waits for a new plan (the service has meanwhile declared it
lost and re-admits it when its liveliness token comes back).

Threads: zenoh runs the subscriber callbacks on its own threads; they only parse and put
the message on a queue. Everything else (motion, publishing, printing) runs in the one
thread of :meth:`Agent.run`.
"""

from __future__ import annotations

import json
import math
import queue
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh

from planner.domain import Domain
from planner.grid import XY
from robot_agent.dynamics import Unicycle
from robot_agent.session import client_config, open_with_retry, plan_problem
from robot_agent.world import SlipGuard, World, never
from schemas.messages import BeliefUpdate, Observation, PlanAssignment, Pose
from schemas.messages import key as msg_key
from schemas.missions import (
    TERMINAL,
    AgentState,
    AgentStatus,
    MissionStatusMessage,
    PlanRefusal,
    SenseRequest,
    ZenohCredential,
    ZenohTls,
    mission_key,
    robot_key,
)

STATUS_PERIOD = 0.5
TICK = 0.01
STALL = 1.5  #: seconds without a loop turn after which the plan in progress is abandoned
ANNOUNCE_WAIT = 5.0  #: seconds without a word from the mission before the agent says so


@dataclass
class _Plan:
    msg: PlanAssignment
    received: float
    k: int = 0  #: index in the path of the cell the robot is at (or left)
    seg_start: float = 0.0  #: wall time the current move began
    target: XY | None = None  #: realised end cell of the current move


@dataclass
class Agent:
    robot: str
    mission: str
    connect: str
    domain: Domain
    world: World
    start: XY
    speed: float = 4.0  #: cells per second
    rate: float = 10.0  #: pose messages per second
    lease_ms: int = 2000
    connect_timeout: float = 30.0
    exit_on_end: bool = True
    latency_log: Path | None = None
    verbose: bool = False
    dynamics: str = "grid"  #: "grid": cell to cell at speed; "robotarium": the GTernal unicycle
    credential: ZenohCredential | None = None
    tls: ZenohTls | None = None
    stop: threading.Event = field(default_factory=threading.Event)

    def __post_init__(self) -> None:
        self.cell: XY = (int(self.start[0]), int(self.start[1]))
        self.x, self.y = float(self.cell[0]), float(self.cell[1])
        self.heading = 0.0
        self.step = 0
        self.plan_id = -1
        self.state = AgentState.IDLE
        self.refused: PlanRefusal | None = None
        self.heard = False  #: a message of the mission arrived (its plan, sense, status...)
        self.trail: list[XY] = []
        self.plan: _Plan | None = None
        self.pending: PlanAssignment | None = None
        self.inbox: queue.Queue[tuple[str, Any, float]] = queue.Queue()
        self.rng = self.world.rng(self.robot)
        self.seq = 0
        self.lat: list[dict[str, Any]] = []
        self.ended: str | None = None
        self.joint: dict[int, Any] = {}  #: JointPlan paths by plan id (the latest few)
        self.guards: dict[int, SlipGuard] = {}
        self.stalls = 0
        self.body = Unicycle(self.x, self.y, 0.0) if self.dynamics == "robotarium" else None
        self.body_time: float | None = None

    # -- zenoh callbacks (zenoh threads): parse and queue, nothing else ---------------------
    def _cb(self, kind: str, model: Any) -> Any:
        def on(sample: zenoh.Sample) -> None:
            now = time.time()
            try:
                msg = model.model_validate_json(sample.payload.to_bytes())
            except Exception:
                return
            self.inbox.put((kind, msg, now))

        return on

    def _on_joint(self, sample: zenoh.Sample) -> None:
        # parsed in the main thread with plain json (it is large: model validation of 35
        # paths takes ~0.5 ms, and would delay the receipt of the plans behind it)
        self.inbox.put(("joint", sample.payload.to_bytes(), time.time()))

    def _guard(self, plan_id: int) -> Any:
        """The slip veto for plan ``plan_id``: its :class:`SlipGuard`, or no slip at all."""
        g = self.guards.get(plan_id)
        if g is None:
            paths = self.joint.get(plan_id)
            if paths is None:
                return None
            try:
                g = SlipGuard(paths, self.robot)
            except (ValueError, KeyError, TypeError, IndexError):
                return None
            self.guards = {plan_id: g}
        return g

    # -- main loop ---------------------------------------------------------------------------
    def run(self) -> int:
        m, r = self.mission, self.robot
        session = open_with_retry(
            lambda: client_config(self.connect, self.lease_ms, self.credential, self.tls),
            self.connect_timeout,
            self.stop,
        )
        try:
            self.session = session
            token = session.liveliness().declare_token(robot_key(m, r, "alive"))
            topics = (
                (msg_key(m, r, "plan"), "plan", PlanAssignment),
                (mission_key(m, "sense"), "sense", SenseRequest),
                (mission_key(m, "belief"), "belief", BeliefUpdate),
                (mission_key(m, "status"), "status", MissionStatusMessage),
            )
            subs = [session.declare_subscriber(k, self._cb(kind, mdl)) for k, kind, mdl in topics]
            subs.append(session.declare_subscriber(mission_key(m, "plan"), self._on_joint))
            self.pub_pose = session.declare_publisher(msg_key(m, r, "pose"))
            self.pub_status = session.declare_publisher(robot_key(m, r, "status"))
            self.pub_obs = session.declare_publisher(msg_key(m, r, "observation"))
            self._loop()
            for s in subs:
                s.undeclare()
            token.undeclare()
        finally:
            session.close()
            self._write_latency()
        return 0

    def _loop(self) -> None:
        next_pose = 0.0
        next_status = 0.0
        last = time.time()
        silent_until: float | None = last + ANNOUNCE_WAIT
        while not self.stop.is_set():
            now = time.time()
            if silent_until is not None and now >= silent_until:
                silent_until = None
                if not self.heard:
                    sys.stderr.write(
                        f"agent {self.robot}: connected to {self.connect}, but no mission"
                        f" {self.mission!r} has been announced in {ANNOUNCE_WAIT:g} s"
                        " (no plan or status): check --mission; still waiting\n"
                    )
                    sys.stderr.flush()
            if now - last > STALL and self.plan is not None:
                self._abandon(now - last)
            last = now
            try:
                kind, msg, at = self.inbox.get(timeout=TICK)
                self._handle(kind, msg, at)
                while True:
                    kind, msg, at = self.inbox.get_nowait()
                    self._handle(kind, msg, at)
            except queue.Empty:
                pass
            if self.ended is not None and self.exit_on_end:
                self._publish_status()
                return
            now = time.time()
            self._advance(now)
            if now >= next_pose:
                self._publish_pose(now)
                next_pose = now + 1.0 / self.rate
            if now >= next_status:
                self._publish_status()
                next_status = now + STATUS_PERIOD

    def _abandon(self, gap: float) -> None:
        """After a stall: stay on the cell (the move in progress is undone) and wait."""
        self.stalls += 1
        self._log(f"stalled {gap:.1f} s: plan {self.plan_id} abandoned at {self.cell}")
        self.plan = None
        self.x, self.y = float(self.cell[0]), float(self.cell[1])
        self.state = AgentState.DEVIATED
        self._publish_status()

    def _handle(self, kind: str, msg: Any, at: float) -> None:
        self.heard = True
        if kind == "joint":
            try:
                obj = json.loads(msg)
                pid, paths = int(obj["plan_id"]), obj["paths"]
            except (ValueError, KeyError, TypeError):
                return
            if obj.get("mission") != self.mission or not isinstance(paths, dict):
                return
            self.joint[pid] = paths
            for old in sorted(self.joint)[:-3]:
                del self.joint[old]
            return
        if kind == "plan":
            if msg.plan_id <= self.plan_id:
                return
            if self.pending is not None and msg.plan_id <= self.pending.plan_id:
                return
            moving = self.plan is not None and self.plan.target is not None
            why = plan_problem(
                msg, self.mission, self.robot, self.domain, None if moving else self.cell
            )
            if why is not None:
                self._refuse(msg, why)
                return
            self.lat.append(
                {
                    "kind": "plan",
                    "plan_id": msg.plan_id,
                    "phase": msg.phase,
                    "sent": msg.stamp,
                    "recv": at,
                }
            )
            self.pending = msg
            self._pending_at = at
            if self.plan is None or self.plan.target is None:
                self._start_pending(at)
        elif kind == "sense":
            if self.robot not in msg.robots or msg.mission != self.mission:
                return
            lm = self.domain.landmarks[self.domain.landmark_index(msg.landmark)]
            if self.cell not in lm.slots or self.state == "moving":
                self._log(f"asked to sense at {msg.landmark} but not on a slot ({self.cell})")
                return
            obs = Observation(
                mission=self.mission,
                stamp=time.time(),
                seq=self._next_seq(),
                landmark=msg.landmark,
                robots=list(msg.robots),
                observation=self.world.read(msg.landmark, self.robot, msg.accuracy),
                step=msg.step,
            )
            self.pub_obs.put(obs.model_dump_json())
        elif kind == "belief":
            cause = msg.cause
            self.lat.append(
                {
                    "kind": "belief",
                    "step": msg.step,
                    "sent": msg.stamp,
                    "obs": None if cause is None else cause.stamp,
                    "recv": at,
                }
            )
        elif kind == "status":
            if msg.status in TERMINAL and msg.mission == self.mission:
                self.ended = msg.status

    def _refuse(self, msg: PlanAssignment, why: str) -> None:
        """Keep the current plan; report the refusal (in every status from now on)."""
        self.refused = PlanRefusal(plan_id=msg.plan_id, reason=why[:300])
        sys.stderr.write(f"agent {self.robot}: refused plan {msg.plan_id}: {why}\n")
        sys.stderr.flush()
        self._publish_status()

    def _start_pending(self, now: float) -> None:
        msg = self.pending
        assert msg is not None
        self.pending = None
        self.plan_id = msg.plan_id
        self.trail = []
        self.step = msg.start_step
        p = _Plan(msg, self._pending_at, seg_start=now)
        self.plan = p
        if tuple(msg.path[0]) != self.cell:
            self._log(f"plan {msg.plan_id} starts at {msg.path[0]}, robot is at {self.cell}")
            self.state = AgentState.DEVIATED
            self.plan = None
        elif len(msg.path) == 1:
            self.state = AgentState.DONE
            self.plan = None
        else:
            self.state = AgentState.MOVING
            self._begin_move(p, now)
        self._publish_status(received=p.received)

    def _begin_move(self, p: _Plan, now: float) -> None:
        u = tuple(p.msg.path[p.k])
        v = tuple(p.msg.path[p.k + 1])
        g = self._guard(p.msg.plan_id)
        safe = never if g is None else g.at(p.k)
        p.target = self.world.move(u, v, self.rng, safe)  # type: ignore[arg-type]
        p.seg_start = now
        if p.target != u:
            self.heading = math.atan2(p.target[1] - u[1], p.target[0] - u[0])

    def _advance(self, now: float) -> None:
        self._advance_plan(now)
        if self.body is not None:  # --dynamics robotarium: publish the unicycle's pose
            p, last = self.plan, self.body_time if self.body_time is not None else now
            target = p.target if p is not None and p.target is not None else self.cell
            self.body_time = last + self.body.advance(target, now - last)
            self.x, self.y, self.heading = self.body.x, self.body.y, self.body.heading

    def _advance_plan(self, now: float) -> None:
        p = self.plan
        if p is None or p.target is None:
            return
        dt = 1.0 / self.speed
        while p.target is not None and now - p.seg_start >= dt:
            self.cell = p.target
            self.x, self.y = float(self.cell[0]), float(self.cell[1])
            self.step += 1
            self.trail.append(self.cell)
            p.k += 1
            planned = tuple(p.msg.path[p.k])
            seg_end = p.seg_start + dt
            p.target = None
            if self.cell != planned:
                self.state = AgentState.DEVIATED
                self.plan = None
                self._log(f"slipped to {self.cell} instead of {planned}")
                self._publish_status()
                break
            if self.pending is not None:
                self._start_pending(now)
                return
            if p.k == len(p.msg.path) - 1:
                self.state = AgentState.DONE
                self.plan = None
                self._publish_status()
                break
            self._begin_move(p, seg_end)
        if self.plan is not None and self.plan.target is not None:
            f = min(1.0, (now - self.plan.seg_start) * self.speed)
            u = self.cell
            v = self.plan.target
            self.x = u[0] + (v[0] - u[0]) * f
            self.y = u[1] + (v[1] - u[1]) * f
        elif self.pending is not None:
            self._start_pending(now)

    # -- publishing --------------------------------------------------------------------------
    def _next_seq(self) -> int:
        self.seq += 1
        return self.seq

    def _publish_pose(self, now: float) -> None:
        pose = Pose(
            mission=self.mission,
            stamp=now,
            seq=self._next_seq(),
            robot=self.robot,
            x=self.x,
            y=self.y,
            heading=self.heading,
            cell=self.cell,
            step=self.step,
        )
        self.pub_pose.put(pose.model_dump_json())

    def _publish_status(self, received: float | None = None) -> None:
        st = AgentStatus(
            mission=self.mission,
            stamp=time.time(),
            seq=self._next_seq(),
            robot=self.robot,
            plan_id=self.plan_id,
            state=self.state,
            cell=self.cell,
            step=self.step,
            speed=self.speed,
            trail=list(self.trail),
            received=received,
            refused=self.refused,
        )
        self.pub_status.put(st.model_dump_json())

    def _log(self, text: str) -> None:
        if self.verbose:
            sys.stderr.write(f"agent {self.robot}: {text}\n")
            sys.stderr.flush()

    def _write_latency(self) -> None:
        if self.latency_log is None:
            return
        with open(self.latency_log, "w") as f:
            json.dump({"robot": self.robot, "events": self.lat}, f)


def run_agent(agent: Agent) -> int:
    """Run until SIGTERM/SIGINT or the mission's end; the session is always closed."""

    def on_signal(signum: int, frame: Any) -> None:
        del signum, frame
        agent.stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    return agent.run()
