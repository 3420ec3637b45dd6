"""A multi-robot path-finding problem given inline: grid rows, cost layers, contexts, robots."""

from __future__ import annotations

from typing import Annotated

from pydantic import Field

from schemas.common import XY, CostValue, Model, Name

MAX_SIDE = 4096
MAX_ROBOTS = 1024
MAX_OBJECTIVES = 16


class ObjectiveSpec(Model):
    """One objective: a name and a per-cell cost layer ``layer[y][x]`` shaped like the grid.

    Entering a cell costs its layer value; a wait costs ``wait_cost`` when given, else the
    value of the cell waited at (the planner's cost convention). No layer: all ones (time).
    """

    name: Name
    layer: (
        Annotated[
            list[Annotated[list[CostValue], Field(max_length=MAX_SIDE)]],
            Field(max_length=MAX_SIDE),
        ]
        | None
    ) = None
    wait_cost: CostValue | None = None


class ContextSpec(Model):
    """A context and its lexicographic order over the objectives (highest priority first)."""

    name: Name
    order: Annotated[list[Name], Field(min_length=1, max_length=MAX_OBJECTIVES)]


class ProblemSpec(Model):
    """An inline problem. ``grid`` holds MovingAI rows: ``.GSLF`` free, ``@OTW`` blocked."""

    grid: Annotated[
        list[Annotated[str, Field(min_length=1, max_length=MAX_SIDE)]],
        Field(min_length=1, max_length=MAX_SIDE),
    ]
    objectives: Annotated[list[ObjectiveSpec], Field(min_length=1, max_length=MAX_OBJECTIVES)] = (
        Field(default_factory=lambda: [ObjectiveSpec(name="time")])
    )
    contexts: Annotated[list[ContextSpec], Field(max_length=64)] = Field(default_factory=list)
    starts: Annotated[list[XY], Field(min_length=1, max_length=MAX_ROBOTS)]
    goals: Annotated[list[XY], Field(min_length=1, max_length=MAX_ROBOTS)]
