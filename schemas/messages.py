"""Zenoh messages between the service (the hub) and the robot agents, as JSON payloads.

Key expressions are versioned and hierarchical; :func:`key` builds them::

    mrcussp/v1/<mission>/robots/<robot>/pose         Pose          agent -> service
    mrcussp/v1/<mission>/robots/<robot>/observation  Observation   agent -> service
    mrcussp/v1/<mission>/robots/<robot>/heartbeat    Heartbeat     agent -> service
    mrcussp/v1/<mission>/robots/<robot>/plan         PlanAssignment service -> agent
    mrcussp/v1/<mission>/belief                      BeliefUpdate  service -> agents

Every message carries ``schema_version``, the mission id, a sender timestamp ``stamp``
(seconds since the epoch) and a per-sender sequence number ``seq`` so receivers can drop
duplicates and reordered messages.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Annotated, Literal

from pydantic import Field

from schemas.common import XY, Model, Name, SchemaVersion

KEY_PREFIX = "mrcussp/v1"
Topic = Literal["pose", "observation", "heartbeat", "plan"]

Probability = Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)]
#: a belief's Shannon entropy (BeliefUpdate, MissionInfo)
ShannonBits = Annotated[
    float, Field(ge=0, allow_inf_nan=False, description="Shannon entropy of the belief, in bits")
]
#: P(the most likely context is not the true one) (BeliefUpdate, MissionInfo)
ErrorProbability = Annotated[
    Probability,
    Field(description="probability that the most likely context is not the true one"),
]
Stamp = Annotated[float, Field(ge=0, allow_inf_nan=False)]


class Phase(StrEnum):
    """A mission's stage: waiting for its robots, stage 1 (inference), stage 2, done."""

    WAITING = "waiting"
    INFERENCE = "inference"
    EXECUTION = "execution"
    DONE = "done"


#: the phase of a plan: stage 1 or stage 2
PlanPhase = Literal[Phase.INFERENCE, Phase.EXECUTION]


def key(mission: str, robot: str | None = None, topic: Topic | Literal["belief"] = "pose") -> str:
    """The key expression of a topic (``robot`` is ignored for ``belief``)."""
    if topic == "belief":
        return f"{KEY_PREFIX}/{mission}/belief"
    if robot is None:
        raise ValueError(f"topic {topic!r} needs a robot id")
    return f"{KEY_PREFIX}/{mission}/robots/{robot}/{topic}"


class _Message(Model):
    schema_version: SchemaVersion = 1
    mission: Name
    stamp: Stamp
    seq: Annotated[int, Field(ge=0)] = 0


class Pose(_Message):
    """A robot's continuous pose and the grid cell it is in, published at a fixed rate."""

    robot: Name
    x: Annotated[float, Field(allow_inf_nan=False)]
    y: Annotated[float, Field(allow_inf_nan=False)]
    heading: Annotated[float, Field(allow_inf_nan=False, description="radians, 0 = +x")]
    cell: XY
    step: Annotated[int, Field(ge=0, description="plan time step the robot is at")]


class Observation(_Message):
    """A joint observation made by a whole team standing on a landmark's slots."""

    landmark: Name
    robots: Annotated[list[Name], Field(min_length=1)]
    observation: Name = Field(description="the element of the landmark's observation set seen")
    step: Annotated[int, Field(ge=0)]


class BeliefUpdate(_Message):
    """The shared belief after fusing an observation (or the prior, with ``cause`` null)."""

    belief: dict[Name, Probability] = Field(description="context name -> probability")
    entropy: Annotated[int, Field(ge=0, description="contexts with positive belief, minus 1")]
    step: Annotated[int, Field(ge=0)]
    cause: Observation | None = None
    collapsed: bool = False
    context: Name | None = Field(
        default=None, description="the inferred context once collapsed (or, noisy, decided)"
    )
    shannon_entropy: ShannonBits = 0.0
    error_probability: ErrorProbability = 0.0
    decided: bool = Field(
        default=False,
        description="stage 1's stop rule holds: collapsed, or (noisy landmarks) the most"
        " probable context reached 1 - delta",
    )
    readings: dict[Name, Name] | None = Field(
        default=None,
        description="noisy landmarks: each team robot's own reading (robot -> member name),"
        " all fused by Bayes' rule; null for the paper's exact observations",
    )


class PlanAssignment(_Message):
    """A path a robot must follow from time step ``start_step`` (cell per step)."""

    robot: Name
    plan_id: Annotated[int, Field(ge=0)]
    phase: PlanPhase
    start_step: Annotated[int, Field(ge=0)]
    path: Annotated[list[XY], Field(min_length=1)]
    landmark: Name | None = Field(default=None, description="landmark whose slot ends the path")
    slot: Annotated[int, Field(ge=0)] | None = None
    sense_at: Annotated[int, Field(ge=0)] | None = Field(
        default=None, description="time step at which the team senses together"
    )


class Heartbeat(_Message):
    robot: Name
    status: Literal["idle", "moving", "sensing", "done", "failed"]
    detail: str | None = None
