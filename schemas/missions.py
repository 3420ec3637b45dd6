"""Live missions: the HTTP models of ``/missions`` and the extra zenoh messages they use.

Besides the topics of :mod:`schemas.messages`, a live mission uses (all JSON payloads)::

    mrcussp/v1/<mission>/robots/<robot>/alive    liveliness token      agent
    mrcussp/v1/<mission>/robots/<robot>/status   AgentStatus           agent -> service
    mrcussp/v1/<mission>/plan                    JointPlan             service -> agents
    mrcussp/v1/<mission>/sense                   SenseRequest          service -> agents
    mrcussp/v1/<mission>/status                  MissionStatusMessage  service -> agents

:func:`mission_key` builds them (and the topics of :func:`schemas.messages.key`).
"""

from __future__ import annotations

from enum import StrEnum
from typing import Annotated, Any, Literal

from pydantic import Field, model_validator

from planner.algorithms import Stage1
from schemas.common import (
    XY,
    Model,
    Name,
    Number,
    SchemaVersion,
    deprecations_used,
    rename_deprecated,
)
from schemas.domain import DomainRef
from schemas.infer import Accuracy, Delta
from schemas.messages import (
    KEY_PREFIX,
    ErrorProbability,
    Phase,
    PlanPhase,
    ShannonBits,
    Stamp,
    _Message,
)

RobotTopic = Literal["pose", "observation", "heartbeat", "plan", "status", "alive"]
MissionTopic = Literal["belief", "plan", "sense", "status"]


class MissionStatus(StrEnum):
    """Where a mission is in its life; the last four are final."""

    PENDING = "pending"
    RUNNING = "running"
    COMPLETED = "completed"
    UNDETERMINED = "undetermined"
    FAILED = "failed"
    CANCELLED = "cancelled"


MissionState = MissionStatus  #: the former name
TERMINAL: frozenset[str] = frozenset(
    {
        MissionStatus.COMPLETED,
        MissionStatus.UNDETERMINED,
        MissionStatus.FAILED,
        MissionStatus.CANCELLED,
    }
)


class AgentState(StrEnum):
    """What an agent does with its current plan (``deviated``: slipped or stalled off it)."""

    IDLE = "idle"
    MOVING = "moving"
    DONE = "done"
    DEVIATED = "deviated"


def robot_key(mission: str, robot: str, topic: RobotTopic) -> str:
    return f"{KEY_PREFIX}/{mission}/robots/{robot}/{topic}"


def mission_key(mission: str, topic: MissionTopic) -> str:
    return f"{KEY_PREFIX}/{mission}/{topic}"


def member_name(member: Any) -> str:
    """The name of an observation-set member: its contexts, sorted, joined by ``:``."""
    return ":".join(sorted(str(c) for c in member))


class PlanRefusal(Model):
    """A plan an agent would not follow: it leaves the map, enters a blocked cell, moves
    more than one cell in a step, does not start where the robot is, or names another
    mission or robot."""

    plan_id: Annotated[int, Field(ge=0)]
    reason: Annotated[str, Field(max_length=300)]


class AgentStatus(_Message):
    """What an agent is doing with its current plan; sent on every change and at 2 Hz."""

    robot: Name
    plan_id: Annotated[int, Field(ge=-1)] = -1
    state: AgentState
    cell: XY
    step: Annotated[int, Field(ge=0)]
    speed: Annotated[float, Field(gt=0, allow_inf_nan=False, description="cells per second")]
    trail: list[XY] = Field(
        default_factory=list, description="cells reached during plan ``plan_id``, in order"
    )
    received: Stamp | None = Field(default=None, description="when plan ``plan_id`` arrived")
    refused: PlanRefusal | None = Field(
        default=None, description="the latest plan this agent refused, and why"
    )


class SenseRequest(_Message):
    """The service asks a team standing on a landmark's slots to observe together."""

    landmark: Name
    robots: Annotated[list[Name], Field(min_length=1)]
    step: Annotated[int, Field(ge=0)]
    accuracy: Accuracy | None = Field(
        default=None,
        description="the mission's symmetric accuracy (its MissionRequest.accuracy): the"
        " agents' simulated sensors read with it unless their world file sets its own; null:"
        " the domain's own observation model",
    )


class JointPlan(_Message):
    """Every robot's path of one plan, sent to the whole mission before the robots'
    :class:`schemas.messages.PlanAssignment`; the agents' simulators use it so that a slip
    never takes a robot onto a cell another robot is on or may reach during the plan."""

    plan_id: Annotated[int, Field(ge=1)]
    phase: PlanPhase
    start_step: Annotated[int, Field(ge=0)]
    paths: dict[Name, list[XY]] = Field(
        description="robot -> cell per time step from ``start_step`` (all the same start)"
    )


class MissionStatusMessage(_Message):
    status: MissionStatus
    detail: str | None = None


class MissionRequest(Model):
    """``POST /missions``: a live mission of agents already (or soon) connected to the hub."""

    schema_version: SchemaVersion = 1
    id: Name | None = Field(default=None, description="mission id (default: a fresh one)")
    domain: Name | DomainRef = Field(
        description="a built-in domain by name (e.g. 'salp-hardware'), or a domain as /plan"
        ' and /infer take it: {"name": <built-in>} or {"inline": <mrcussp-domain JSON>}'
        " (the agents must be started with the same domain, e.g. from a file); its"
        " ``robots``, when given, is the robot count unless ``robots`` is"
    )
    robots: Annotated[int, Field(ge=1, le=64)] | list[Name] = Field(
        default=5,
        description="robot ids (robot i takes the domain's start and goal i), or a count"
        " (ids r0..r<n-1>)",
    )
    stage1: Stage1 = Field(default=Stage1.CIMOP, description="the stage-1 algorithm")
    stage2: str = Field(
        default="lcbs",
        max_length=16,
        description="the stage-2 planner, a registry name that takes an order (lcbs, cbs,"
        " scalarized, mocbs, anytime; GET /algorithms). 'anytime' emits 'progress' events"
        " (best total, lower bound, gap per objective, elapsed) while it runs, and its plan"
        " event reports the final total, bound and gap",
    )
    algorithm: Stage1 | None = Field(
        default=None,
        description="deprecated (one version): the old name of stage1",
        json_schema_extra={"deprecated": True},
    )
    true_context: Name | None = Field(
        default=None,
        description="the context the agents' world simulators use, for the report only: the"
        " service never reads it while planning; it learns the context from observations",
    )
    accuracy: Accuracy | None = Field(
        default=None,
        description="noisy observations (issue 15): every landmark with two or more"
        " observation members is read by each robot with this symmetric accuracy (the true"
        " member with probability p, the others evenly), replacing the domain's own 'noise';"
        " the team's readings are fused by Bayes' rule. Default: the domain as is",
    )
    delta: Delta = Field(
        default=0.01,
        description="noisy domains: stage 1 is decided once the most probable context reaches"
        " 1 - delta (ignored when every observation is exact: the paper stops at H = 0)",
    )

    @model_validator(mode="before")
    @classmethod
    def _old_names(cls, data: object) -> object:
        return rename_deprecated(data, {"algorithm": "stage1"})

    @property
    def deprecations(self) -> list[str]:
        return deprecations_used(self, {"algorithm": "stage1"})


class RobotInfo(Model):
    id: Name
    index: int
    alive: bool
    cell: XY | None
    goal: XY
    state: AgentState | None
    plan_id: int


class MissionInfo(Model):
    """``GET /missions/{id}``."""

    schema_version: SchemaVersion = 1
    id: Name
    domain: Name
    stage1: str
    stage2: str = Field(default="lcbs", description="the stage-2 planner")
    algorithm: str = Field(
        description="deprecated (one version): the same as stage1",
        json_schema_extra={"deprecated": True},
    )
    status: MissionStatus
    detail: str | None
    phase: Phase
    step: int
    plan_id: int
    belief: dict[str, float]
    entropy: int
    collapsed: bool
    inferred_context: str | None
    order: list[str] | None
    collapse_step: int | None
    observed: list[str] = Field(
        description="landmarks sensed, in order (a noisy landmark may appear more than once)"
    )
    shannon_entropy: ShannonBits = 0.0
    error_probability: ErrorProbability = 0.0
    decided: bool = Field(
        default=False,
        description="stage 1's stop rule holds: H = 0, or under noise the most probable"
        " context reached 1 - delta",
    )
    accuracy: float | None = Field(default=None, description="the request's accuracy")
    delta: float = Field(default=0.01, description="the request's delta")
    robots: list[RobotInfo]
    lost: list[str]
    replans: int
    owner: str | None = Field(
        default=None, description="the name of the token that created it (none: no auth)"
    )
    costs: dict[str, list[Number]] = Field(
        default_factory=dict,
        description="per robot, executed stage-2 cost vector (int for an integral objective)",
    )
    objectives: list[str]
    true_context: str | None
    events: int
    created: Stamp
    updated: Stamp


HUB_NAMESPACE = "mrcussp/hub"  #: robots' logins each have a key namespace below it


class ZenohCredential(Model):
    """One robot's zenoh login on the service's hub (``mrcussp agent --credentials FILE``
    reads this document). Issued when the mission is created; valid until it ends."""

    schema_version: SchemaVersion = 1
    mission: Name
    robot: Name
    user: Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.\-]+$")]
    password: Annotated[str, Field(min_length=16, max_length=128)]

    @property
    def namespace(self) -> str:
        """The key namespace the hub confines this login to (``mrcussp/hub/<user>``): the
        agent's session sets it as its zenoh ``namespace``, so its keys stay as written."""
        return f"{HUB_NAMESPACE}/{self.user}"


class ZenohTls(Model):
    """PEM files for mutual TLS on a zenoh link: this side's key and certificate, and the
    CA both sides trust (the hub's certificate names the host it is reached by)."""

    ca: Annotated[str, Field(min_length=1)]
    cert: Annotated[str, Field(min_length=1)]
    key: Annotated[str, Field(min_length=1)]

    def link_config(self, listen: bool) -> dict[str, str | bool]:
        """The ``transport/link/tls`` section of the listening or the connecting side."""
        side = "listen" if listen else "connect"
        return {
            "root_ca_certificate": self.ca,
            f"{side}_private_key": self.key,
            f"{side}_certificate": self.cert,
            "enable_mtls": True,
        }


class MissionCreated(MissionInfo):
    """``POST /missions`` (201): the mission, and each robot's hub credentials (``null``
    when the hub does not authenticate, e.g. a client of an external router)."""

    credentials: dict[Name, ZenohCredential] | None = None
    warnings: list[str] = Field(
        default_factory=list,
        description="deprecated spellings the request used, each with its replacement"
        " (the answer then also has the header Deprecation: true)",
    )


class MissionPage(Model):
    """``GET /missions``: one page of missions, newest first."""

    schema_version: SchemaVersion = 1
    missions: list[MissionInfo]
    total: Annotated[int, Field(ge=0)]
    offset: Annotated[int, Field(ge=0)]
    limit: Annotated[int, Field(ge=1)]
    next_offset: int | None = Field(description="the next page's offset; null on the last page")
