"""A multi-robot path-finding instance: grid, cost model, starts and goals.

Example
-------
>>> from planner.grid import Grid
>>> from planner.costs import CostModel
>>> g = Grid.from_strings(["...", "..."])
>>> p = MapfProblem(g, CostModel.unit(g), starts=((0, 0), (2, 0)), goals=((2, 0), (0, 0)))
>>> p.num_agents
2
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from planner.costs import CostModel
from planner.errors import InvalidProblem
from planner.grid import XY, Grid


@dataclass(frozen=True, eq=False)
class MapfProblem:
    """Starts and goals in ``(x, y)``; validated on construction."""

    grid: Grid
    costs: CostModel
    starts: tuple[XY, ...]
    goals: tuple[XY, ...]

    def __post_init__(self) -> None:
        starts = tuple((int(x), int(y)) for x, y in self.starts)
        goals = tuple((int(x), int(y)) for x, y in self.goals)
        object.__setattr__(self, "starts", starts)
        object.__setattr__(self, "goals", goals)
        if self.costs.grid is not self.grid:
            raise InvalidProblem("the cost model was built for another grid")
        if len(starts) != len(goals):
            raise InvalidProblem(f"{len(starts)} starts but {len(goals)} goals")
        if not starts:
            raise InvalidProblem("at least one robot is required")
        check_cells(self.grid, starts, "start")
        check_cells(self.grid, goals, "goal")

    @property
    def num_agents(self) -> int:
        return len(self.starts)

    @property
    def start_cells(self) -> tuple[int, ...]:
        return tuple(self.grid.cell(s) for s in self.starts)

    @property
    def goal_cells(self) -> tuple[int, ...]:
        return tuple(self.grid.cell(g) for g in self.goals)


def check_cells(grid: Grid, cells: Sequence[XY], what: str) -> None:
    """Raise :class:`InvalidProblem` unless every cell is free, in bounds and distinct."""
    seen: dict[XY, int] = {}
    for i, xy in enumerate(cells):
        if not grid.in_bounds(xy):
            raise InvalidProblem(
                f"robot {i}: {what} (x={xy[0]}, y={xy[1]}) is outside the"
                f" {grid.width}x{grid.height} map"
            )
        if not grid.is_free(xy):
            raise InvalidProblem(f"robot {i}: {what} (x={xy[0]}, y={xy[1]}) is on an obstacle")
        if xy in seen:
            raise InvalidProblem(
                f"robots {seen[xy]} and {i} share the {what} (x={xy[0]}, y={xy[1]})"
            )
        seen[xy] = i
