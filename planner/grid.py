"""4-connected grid maps.

Coordinates at every public interface are ``(x, y)`` = (column, row), as in MovingAI
``.scen`` files. Inside the search, a cell is the integer ``y * width + x``.

Example
-------
>>> g = Grid.from_strings(["..@", "..."])
>>> g.width, g.height, g.is_free((2, 0)), g.is_free((2, 1))
(3, 2, False, True)
>>> sorted(g.xy(c) for c in g.neighbors[g.cell((0, 0))])
[(0, 1), (1, 0)]
"""

from __future__ import annotations

import functools
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from planner.errors import InvalidProblem

#: MovingAI cell characters that a robot may occupy.
PASSABLE_CHARS = frozenset(".GSLF")
#: MovingAI cell characters that block a robot.
BLOCKED_CHARS = frozenset("@OTW")

XY = tuple[int, int]


@dataclass(frozen=True, eq=False)
class Grid:
    """An immutable 4-connected grid; ``passable[y, x]`` is True for free cells."""

    passable: np.ndarray
    name: str = ""
    neighbors: tuple[tuple[int, ...], ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        arr = np.asarray(self.passable)
        if arr.ndim != 2 or arr.shape[0] == 0 or arr.shape[1] == 0:
            raise InvalidProblem(f"grid must be a non-empty 2-D array, got shape {arr.shape}")
        arr = arr.astype(np.bool_, copy=True)
        arr.setflags(write=False)
        object.__setattr__(self, "passable", arr)
        h, w = arr.shape
        flat = arr.ravel()
        nbrs: list[tuple[int, ...]] = []
        for c in range(h * w):
            if not flat[c]:
                nbrs.append(())
                continue
            y, x = divmod(c, w)
            out = []
            for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                nx, ny = x + dx, y + dy
                if 0 <= nx < w and 0 <= ny < h and flat[ny * w + nx]:
                    out.append(ny * w + nx)
            nbrs.append(tuple(out))
        object.__setattr__(self, "neighbors", tuple(nbrs))

    # -- construction -------------------------------------------------------------------
    @classmethod
    def from_strings(cls, rows: Sequence[str], name: str = "") -> Grid:
        """Build a grid from MovingAI-style rows of characters."""
        if not rows:
            raise InvalidProblem("grid has no rows")
        width = len(rows[0])
        cells = np.zeros((len(rows), width), dtype=np.bool_)
        for y, row in enumerate(rows):
            if len(row) != width:
                raise InvalidProblem(f"row {y} has {len(row)} cells, expected {width}")
            for x, ch in enumerate(row):
                if ch in PASSABLE_CHARS:
                    cells[y, x] = True
                elif ch not in BLOCKED_CHARS:
                    raise InvalidProblem(f"unknown map character {ch!r} at (x={x}, y={y})")
        return cls(cells, name=name)

    # -- geometry -----------------------------------------------------------------------
    # the geometry is read in inner loops: kept after the first read (the grid is immutable)
    @functools.cached_property
    def width(self) -> int:
        return int(self.passable.shape[1])

    @functools.cached_property
    def height(self) -> int:
        return int(self.passable.shape[0])

    @functools.cached_property
    def size(self) -> int:
        """Number of cells (free or not)."""
        return self.width * self.height

    @property
    def free_cells(self) -> int:
        return int(self.passable.sum())

    @functools.cached_property
    def free_index(self) -> np.ndarray:
        """The free cells' indices, ascending (read-only; made on first use).

        >>> Grid.from_strings([".@", ".."]).free_index.tolist()
        [0, 2, 3]
        """
        out = np.flatnonzero(self.passable.ravel())
        out.setflags(write=False)
        return out

    def in_bounds(self, xy: XY) -> bool:
        x, y = xy
        return 0 <= x < self.width and 0 <= y < self.height

    def is_free(self, xy: XY) -> bool:
        return self.in_bounds(xy) and bool(self.passable[xy[1], xy[0]])

    def cell(self, xy: XY) -> int:
        """Cell index of ``(x, y)``; raises :class:`InvalidProblem` when out of bounds."""
        x, y = int(xy[0]), int(xy[1])
        if not (0 <= x < self.width and 0 <= y < self.height):
            raise InvalidProblem(
                f"cell (x={x}, y={y}) is outside the {self.width}x{self.height} map"
            )
        return y * self.width + x

    def xy(self, cell: int) -> XY:
        y, x = divmod(int(cell), self.width)
        return (x, y)

    def step_distances(self, target: int, banned: int = -1) -> list[int]:
        """Number of moves from every cell to ``target`` (-1: unreachable), the edge
        between ``banned`` and ``target`` cut (breadth first; the Python reference of
        :func:`planner._kernel.step_distances`).

        >>> Grid.from_strings(["...", "..."]).step_distances(0, banned=1)
        [0, 3, 4, 1, 2, 3]
        """
        nbrs = self.neighbors
        d = [-1] * len(nbrs)
        d[target] = 0
        queue = deque([target])
        while queue:
            u = queue.popleft()
            for w in nbrs[u]:
                if d[w] < 0 and not (u == target and w == banned):
                    d[w] = d[u] + 1
                    queue.append(w)
        return d

    def adjacent(self, a: int, b: int) -> bool:
        """True when ``b`` is ``a`` (a wait) or one of its 4 neighbours."""
        return a == b or b in self.neighbors[a]
