"""A mission's state, its inputs from the hub and its reports (the controller that drives
it is :class:`service.missions.controller.Mission`, built on this base)."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from planner.belief import Belief, entropy
from planner.domain import Domain
from planner.observation import error_probability, shannon_entropy, stage1_done
from schemas.messages import Observation, Pose
from schemas.missions import (
    TERMINAL,
    AgentState,
    AgentStatus,
    MissionInfo,
    MissionStatus,
    Phase,
    RobotInfo,
)
from service import missions_worker as mw
from service.missions.events import EventLog, StreamLimits
from service.missions.state import Cell, MissionRecord, RobotState

log = logging.getLogger("service.missions")

POSE_EVENT_PERIOD = 0.5  #: seconds between two pose events of one robot on the stream


@dataclass
class MissionConfig:
    time_limit: float = 30.0
    grace: float = 2.0
    start_timeout: float = 30.0
    sense_timeout: float = 5.0
    plan_slack: float = 5.0


class Pool(Protocol):
    async def run(self, fn: Callable[..., Any], *args: Any, timeout: float) -> Any: ...


class HubPort(Protocol):
    def put(self, key: str, payload: str) -> None: ...


class StorePort(Protocol):
    async def save(self, mission: str, status: str, state: str, info: str) -> None: ...

    def event_nowait(self, mission: str, seq: int, kind: str, data: dict[str, Any]) -> None: ...


class Context(Protocol):
    """What a mission needs from its manager."""

    pool: Pool
    hub: HubPort
    store: StorePort
    config: MissionConfig
    streams: StreamLimits


class MissionError(Exception):
    """A mission that cannot start or go on; ``field`` names the request field at fault."""

    def __init__(self, reason: str, field: str = "body") -> None:
        super().__init__(reason)
        self.field = field

    def details(self) -> list[Any]:
        from schemas.common import ErrorDetail

        return [ErrorDetail(field=self.field, reason=str(self))]


class MissionBase:
    """State (:attr:`st`, persisted), robots (live only), the event log, the inputs."""

    def __init__(
        self,
        st: MissionRecord,
        domain: Domain,
        dspec: mw.DomainSpec,
        ctx: Context,
        events: list[dict[str, Any]] | None = None,
    ) -> None:
        self.st = st
        #: the domain as the mission reads it: with the request's accuracy (issue 15)
        self.dom = domain.with_accuracy(st.accuracy)
        self.dspec = dspec  #: what the solver workers get: a built-in name or (digest, JSON)
        self.ctx = ctx
        self.robots = {r: RobotState(id=r, index=i) for i, r in enumerate(st.robots)}
        self.log = EventLog(st.id, ctx.store, ctx.streams, events, st.seq)
        self.answers: dict[str, dict[str, Observation]] = {}
        self.task: asyncio.Task[None] | None = None
        self._wake = asyncio.Event()

    @property
    def id(self) -> str:
        return self.st.id

    @property
    def status(self) -> MissionStatus:
        return self.st.status

    @property
    def owner(self) -> str | None:
        return self.st.owner

    @property
    def events(self) -> list[dict[str, Any]]:
        return self.log.events

    @property
    def finished(self) -> bool:
        return self.st.status in TERMINAL

    # -- persistence ------------------------------------------------------------------------
    async def persist(self) -> None:
        self.st.updated = time.time()
        self.st.seq = self.log.seq
        await self.ctx.store.save(
            self.id, self.st.status.value, self.st.model_dump_json(), self.info().model_dump_json()
        )

    def emit(self, kind: str, data: dict[str, Any], persist: bool = True) -> None:
        self.log.emit(kind, data, persist)

    # -- inputs (event loop, from the hub) --------------------------------------------------
    def on_message(self, kind: str, robot: str, msg: Any, at: float) -> None:
        r = self.robots.get(robot)
        if r is None:
            return
        if kind == "alive":
            self._on_alive(r, bool(msg))
        elif kind == "status":
            if not self._on_status(r, msg):
                return
        elif kind == "pose":
            self._on_pose(r, msg, at)
            return
        elif kind == "observation":
            if not r.alive or robot in self.st.lost:
                return
            self.answers.setdefault(msg.landmark, {})[robot] = msg
        self._wake.set()

    def _on_pose(self, r: RobotState, msg: Pose, at: float) -> None:
        if at - r.last_pose_event < POSE_EVENT_PERIOD or self.finished or not r.alive:
            return
        if self._bad_cell(msg.cell) is not None:
            return
        r.last_pose_event = at
        self.emit(
            "pose",
            {
                "robot": r.id,
                "x": round(msg.x, 3),
                "y": round(msg.y, 3),
                "heading": round(msg.heading, 3),
                "cell": list(msg.cell),
                "step": msg.step,
            },
            persist=False,
        )

    def _on_status(self, r: RobotState, msg: AgentStatus) -> bool:
        """Take a status unless it is a fault (reported once per robot and plan); a status
        never re-admits a robot: only its liveliness token does."""
        if msg.refused is not None and msg.refused.plan_id != r.refused:
            r.refused = msg.refused.plan_id
            self.emit(
                "plan_refused",
                {
                    "robot": r.id,
                    "plan_id": msg.refused.plan_id,
                    "reason": msg.refused.reason,
                    "step": self.st.step,
                },
            )
        why = self._status_fault(r, msg)
        if why is not None:
            if msg.plan_id not in r.faulted and len(r.faulted) < 64:
                r.faulted.add(msg.plan_id)
                self.emit(
                    "fault",
                    {"robot": r.id, "plan_id": msg.plan_id, "reason": why, "step": self.st.step},
                )
                log.warning("robot fault", extra={"mission": self.id, "robot": r.id, "why": why})
            return False
        r.state, r.plan_id, r.cell, r.speed = msg.state, msg.plan_id, msg.cell, msg.speed
        r.step = msg.step
        r.trail = list(msg.trail)
        return True

    def _bad_cell(self, c: Cell) -> str | None:
        g = self.dom.grid
        if not g.in_bounds(c):
            return f"cell {tuple(c)} is outside the {g.width}x{g.height} map"
        if not g.is_free(c):
            return f"cell {tuple(c)} is blocked"
        return None

    def _status_fault(self, r: RobotState, msg: AgentStatus) -> str | None:
        """Why this status cannot be true of the plan the robot was sent; ``None`` if it can
        (a slip moves a robot to a free neighbour, so a trail moves one cell a step)."""
        for c in (msg.cell, *msg.trail):
            bad = self._bad_cell(c)
            if bad is not None:
                return bad
        if msg.plan_id > self.st.plan_id:
            return f"reports plan {msg.plan_id}; the latest sent is {self.st.plan_id}"
        cur = self.st.current
        if cur is None or msg.plan_id != cur.plan_id or r.id not in cur.ids:
            return None
        path = cur.path(r.id)
        prev = path[0]
        for c in msg.trail:
            if abs(c[0] - prev[0]) + abs(c[1] - prev[1]) > 1:
                return f"trail jumps from {tuple(prev)} to {tuple(c)}, off its plan"
            prev = c
        if msg.trail and tuple(msg.cell) != tuple(msg.trail[-1]):
            return f"at {tuple(msg.cell)} but its trail ends at {tuple(msg.trail[-1])}"
        return None

    def _on_alive(self, r: RobotState, alive: bool) -> None:
        if alive == r.alive or self.finished:
            return  # after the end, agents leaving do not change the final report
        r.alive = alive
        lost = self.st.lost
        if not alive:
            r.state = None
            if r.id not in lost:
                lost.append(r.id)
            self.emit(
                "robot_lost",
                {"robot": r.id, "reason": "liveliness token lost", "step": self.st.step},
            )
            log.warning("robot lost", extra={"mission": self.id, "robot": r.id})
        elif r.id in lost:
            lost.remove(r.id)
            self.emit("robot_readmitted", {"robot": r.id, "step": self.st.step})
            log.info("robot readmitted", extra={"mission": self.id, "robot": r.id})
        self._wake.set()

    async def _wait_until(self, pred: Callable[[], bool], timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not pred():
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            self._wake.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._wake.wait(), min(left, 1.0))
        return True

    # -- helpers ------------------------------------------------------------------------------
    @property
    def b(self) -> Belief:
        return Belief(self.dom.context_names, tuple(self.st.belief))

    @property
    def noisy(self) -> bool:
        """Some landmark's readings can be wrong: fuse by Bayes' rule, decide at 1 - delta."""
        return self.dom.noisy

    def stop_rule(self, b: Belief) -> bool:
        """Stage 1's stop rule (:func:`planner.observation.stage1_done`) for belief ``b``:
        ``H(b) = 0``, or under noise the most probable context at ``1 - delta``."""
        return stage1_done(b, self.st.delta, self.noisy)

    def settled(self) -> bool:
        """The stop rule holds for the mission's belief."""
        return self.stop_rule(self.b)

    def error_probability(self) -> float:
        """``1 - max_c b(c)``, kept in [0, 1] against rounding (it is a schema probability)."""
        return min(1.0, max(0.0, error_probability(self.b)))

    def stationary(self, r: str) -> bool:
        st = self.robots[r]
        return st.alive and st.state not in (None, AgentState.MOVING)

    def live(self) -> list[str]:
        """Robots that can take a plan: alive, not lost, stationary, position known."""
        return [
            r
            for r in self.st.robots
            if r not in self.st.lost and self.stationary(r) and self.robots[r].cell is not None
        ]

    def cell(self, r: str) -> Cell:
        c = self.robots[r].cell
        assert c is not None, f"{r} has reported no cell"
        return c

    def goal(self, rid: str) -> Cell:
        return self.dom.goals[self.robots[rid].index]

    def belief_dict(self) -> dict[str, float]:
        return dict(zip(self.dom.context_names, self.st.belief, strict=True))

    def _lose(self, rid: str, reason: str) -> None:
        if rid not in self.st.lost:
            self.st.lost.append(rid)
            self.emit("robot_lost", {"robot": rid, "reason": reason, "step": self.st.step})

    # -- reporting ----------------------------------------------------------------------------
    def info(self) -> MissionInfo:
        st = self.st
        h = entropy(self.b)
        return MissionInfo(
            id=st.id,
            owner=st.owner,
            domain=st.domain,
            stage1=st.algorithm,
            stage2=st.stage2,
            algorithm=st.algorithm,
            status=st.status,
            detail=st.detail,
            phase=Phase.DONE if self.finished else st.phase,
            step=st.step,
            plan_id=st.plan_id,
            belief=self.belief_dict(),
            entropy=h,
            collapsed=h == 0,
            inferred_context=st.inferred,
            order=None if st.inferred is None else list(self.dom.order_names(st.inferred)),
            collapse_step=st.collapse_step,
            observed=st.observed,
            shannon_entropy=shannon_entropy(self.b),
            error_probability=self.error_probability(),
            decided=self.settled(),
            accuracy=st.accuracy,
            delta=st.delta,
            robots=[
                RobotInfo(
                    id=r,
                    index=rs.index,
                    alive=rs.alive and r not in st.lost,
                    cell=rs.cell,
                    goal=self.goal(r),
                    state=rs.state,
                    plan_id=rs.plan_id,
                )
                for r, rs in self.robots.items()
            ],
            lost=st.lost,
            replans=st.replans,
            costs=st.costs,
            objectives=list(self.dom.costs.names),
            true_context=st.true_context,
            events=len(self.log.events),
            created=st.created,
            updated=st.updated,
        )

    def replay(self) -> dict[str, Any]:
        """Everything needed to replay the mission: trajectories, events, final state."""
        return {
            "format": "mrcussp-mission-replay",
            "version": 1,
            "mission": self.info().model_dump(mode="json"),
            "trajectories": {r: [list(c) for c in t] for r, t in self.st.trajectories.items()},
            "stage2_start": self.st.stage2_start,
            "events": self.log.events,
        }
