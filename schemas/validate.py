"""``POST /validate``: check a joint plan against a problem with the planner's validator."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import ConfigDict, Field

from schemas.common import XY, CostValue, Model, SchemaVersion
from schemas.problem import MAX_OBJECTIVES, MAX_ROBOTS, ProblemSpec

MAX_PATH = 100_000


class ValidateRequest(Model):
    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                {
                    "problem": {"grid": ["..."], "starts": [[0, 0]], "goals": [[2, 0]]},
                    "paths": [[[0, 0], [1, 0], [2, 0]]],
                    "costs": [[2]],
                }
            ]
        },
    )

    schema_version: SchemaVersion = 1
    problem: ProblemSpec
    paths: Annotated[
        list[Annotated[list[XY], Field(max_length=MAX_PATH)]], Field(max_length=MAX_ROBOTS)
    ]
    costs: (
        Annotated[
            list[Annotated[list[CostValue], Field(max_length=MAX_OBJECTIVES)]],
            Field(max_length=MAX_ROBOTS),
        ]
        | None
    ) = Field(default=None, description="claimed per-robot cost vectors, checked when given")


class ViolationModel(Model):
    kind: Literal[
        "start",
        "goal",
        "bounds",
        "obstacle",
        "move",
        "vertex",
        "swap",
        "stay-at-goal",
        "cost",
        "count",
    ]
    message: str
    robots: list[int]
    time: int | None


class ValidateResponse(Model):
    schema_version: SchemaVersion = 1
    valid: bool
    violations: list[ViolationModel]
