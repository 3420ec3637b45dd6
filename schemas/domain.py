"""Built-in domains over HTTP (``GET /domains``, ``GET /domains/{name}``) and a domain
reference a ``/plan`` may give instead of an inline problem."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from schemas.common import XY, Model, Name, SchemaVersion
from schemas.problem import MAX_ROBOTS, ContextSpec, ObjectiveSpec


class DomainRef(Model):
    """A built-in domain by name, with its first ``robots`` robots (default: all)."""

    name: Name
    robots: Annotated[int, Field(ge=1, le=MAX_ROBOTS)] | None = None


class LandmarkModel(Model):
    name: str
    cell: XY
    configuration: Literal["chain", "ring", "star", "pair"]
    team_size: int
    slots: list[XY] = Field(description="absolute slot cells [x, y], in configuration order")
    observations: list[list[str]] = Field(description="the observation set: context names")


class DomainSummary(Model):
    name: str
    description: str
    width: int
    height: int
    objectives: list[str]
    contexts: list[ContextSpec]
    landmarks: int
    max_robots: int
    slip: float


class DomainDetail(Model):
    schema_version: SchemaVersion = 1
    name: str
    description: str
    width: int
    height: int
    grid: list[str] = Field(description="MovingAI rows: '.' free, '@' blocked")
    objectives: list[ObjectiveSpec] = Field(
        description="names and wait costs; layers only with ?layers=true"
    )
    contexts: list[ContextSpec]
    prior: dict[str, float]
    landmarks: list[LandmarkModel]
    starts: list[XY]
    goals: list[XY]
    slip: float
