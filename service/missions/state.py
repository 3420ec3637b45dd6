"""A live mission's state, typed: what is persisted (:class:`MissionRecord`, one JSON
document per mission, written with ``model_dump_json`` and read with
``model_validate_json``) and what is only known while the service runs
(:class:`RobotState`, rebuilt from the agents' liveliness and status after a restart)."""

from __future__ import annotations

import time
from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, JsonValue

from schemas.messages import PlanPhase
from schemas.missions import AgentState, MissionStatus, Phase

Cell = tuple[int, int]


class _State(BaseModel):
    # extra keys are an error: a row written by another version is quarantined, not guessed
    model_config = ConfigDict(extra="forbid")


class Team(_State):
    """A stage-1 team: the robots sent to one landmark's slots (robot -> slot index)."""

    landmark: str
    robots: list[str]
    slots: dict[str, int]


class SenseSlot(_State):
    """Where a robot of a team senses: the landmark, its slot and the time step."""

    landmark: str
    slot: int
    at: int


class CurrentPlan(_State):
    """The plan in flight: what was sent to each robot (``ids[i]`` follows ``paths[i]``)."""

    plan_id: int
    phase: PlanPhase
    ids: list[str]
    paths: list[list[Cell]]
    teams: list[Team] = Field(default_factory=list)
    start_step: int
    horizon: int
    sense: dict[str, SenseSlot] = Field(default_factory=dict)
    #: the robots' trails are in the trajectories (after a restart past that point)
    recorded: bool = False

    def path(self, robot: str) -> list[Cell]:
        return self.paths[self.ids.index(robot)]


class MissionRecord(_State):
    """Everything a mission needs to resume after a restart (the inline domain document is
    stored once per digest beside it, not in here)."""

    id: str
    domain: str  #: the reported name: a built-in one, or ``inline:<name>:<digest>``
    digest: str | None = None  #: the inline domain's digest, ``None`` for a built-in one
    algorithm: str
    stage2: str = "lcbs"  #: the stage-2 planner's registry name
    true_context: str | None = None
    owner: str | None = None
    robots: list[str]
    status: MissionStatus = MissionStatus.PENDING
    detail: str | None = None
    phase: Phase = Phase.WAITING
    belief: list[float]
    #: noisy observations: the request's symmetric accuracy (``None``: the domain as is) and
    #: the decision threshold (:meth:`planner.domain.Domain.with_accuracy`, issue 15)
    accuracy: float | None = None
    delta: float = 0.01
    observed: list[str] = Field(default_factory=list)
    failed: list[str] = Field(default_factory=list)
    step: int = 0
    plan_id: int = 0
    rounds: int = 0
    replans: int = 0
    lost: list[str] = Field(default_factory=list)
    trajectories: dict[str, list[Cell]]
    stage2_start: dict[str, int] = Field(default_factory=dict)
    collapse_step: int | None = None
    inferred: str | None = None
    undetermined: bool = False
    costs: dict[str, list[int | float]] = Field(default_factory=dict)
    current: CurrentPlan | None = None
    created: float = Field(default_factory=time.time)
    updated: float = Field(default_factory=time.time)
    seq: Annotated[int, Field(ge=0)] = 0  #: the last event's sequence number


class RobotState(BaseModel):
    """One robot as its agent last reported it (not persisted)."""

    id: str
    index: int
    alive: bool = False
    cell: Cell | None = None
    state: AgentState | None = None
    plan_id: int = -1
    step: int = 0
    speed: float = 1.0
    trail: list[Cell] = Field(default_factory=list)
    last_pose_event: float = 0.0
    #: plan ids whose fault was already reported (one event per robot and plan)
    faulted: set[int] = Field(default_factory=set)
    refused: int | None = None  #: the last refused plan id already reported


#: an inline domain document as stored (JSON)
DomainDoc = dict[str, JsonValue]
