"""CBS constraints and the conflict-avoidance table, compiled for the low-level searches.

Time ``t`` counts actions: a robot is at ``path[t]`` at time ``t``. Kinds:

* ``VERTEX (v, t)``: not at ``v`` at time ``t``.
* ``EDGE (u, v, t)``: not moving ``u -> v`` between ``t`` and ``t + 1``.
* ``RANGE (v, t)``: not at ``v`` at any time ``>= t`` (target reasoning, Li et al. 2020).
* ``LENGTH (t)``: final arrival at the goal strictly after ``t``.

Cells are integers (``y * width + x``); keys are integers too so lookups are cheap.
"""

from __future__ import annotations

from bisect import bisect_left
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from enum import Enum


class Kind(str, Enum):
    VERTEX = "vertex"
    EDGE = "edge"
    RANGE = "range"
    LENGTH = "length"


@dataclass(frozen=True)
class Constraint:
    kind: Kind
    agent: int
    t: int
    v: int = -1
    u: int = -1  #: EDGE only: the cell left at time t


@dataclass(frozen=True)
class AgentConstraints:
    """The constraints of one agent in the form the searches query."""

    size: int  #: number of grid cells
    vertex: frozenset[int]  #: ``t * size + v``
    edge: frozenset[int]  #: ``(t * size + u) * size + v``
    ranges: dict[int, int]  #: ``v -> earliest t`` from which ``v`` is forbidden
    min_finish: int  #: final arrival must be later than this (``-1``: no bound)
    last_time: int  #: largest time any constraint mentions (``-1``: none)
    goal_vertex_last: int  #: largest VERTEX time at the agent's goal (``-1``: none)

    @classmethod
    def compile(cls, cons: Iterable[Constraint], size: int, goal: int) -> AgentConstraints:
        vertex, edge = set(), set()
        ranges: dict[int, int] = {}
        min_finish = -1
        last = -1
        goal_last = -1
        for c in cons:
            if c.kind is Kind.VERTEX:
                vertex.add(c.t * size + c.v)
                if c.v == goal and c.t > goal_last:
                    goal_last = c.t
                last = max(last, c.t)
            elif c.kind is Kind.EDGE:
                edge.add((c.t * size + c.u) * size + c.v)
                last = max(last, c.t + 1)
            elif c.kind is Kind.RANGE:
                if c.v not in ranges or c.t < ranges[c.v]:
                    ranges[c.v] = c.t
                last = max(last, c.t)
            else:
                min_finish = max(min_finish, c.t)
                last = max(last, c.t)
        return cls(size, frozenset(vertex), frozenset(edge), ranges, min_finish, last, goal_last)

    def may_finish(self, goal: int, t: int) -> bool:
        """May the agent park at ``goal`` for good from time ``t``?"""
        return t > self.min_finish and t > self.goal_vertex_last and goal not in self.ranges

    def blocked(self, u: int, v: int, t: int) -> bool:
        """Is the action ``u -> v`` taken at time ``t`` forbidden?"""
        s = self.size
        nt = t + 1
        if nt * s + v in self.vertex or (t * s + u) * s + v in self.edge:
            return True
        r = self.ranges.get(v)
        return r is not None and nt >= r


@dataclass(frozen=True)
class ConflictTable:
    """Where the *other* agents are, to break ties toward fewer conflicts."""

    size: int
    vertex: dict[int, int]  #: ``t * size + v`` -> number of agents there
    edge: dict[int, int]  #: ``(t * size + u) * size + v`` -> agents moving u -> v at t
    parked: dict[int, int]  #: ``v`` -> earliest time an agent parks there for good
    visits: dict[int, list[int]]  #: ``v`` -> sorted times other agents are at ``v``
    last_time: int

    @classmethod
    def build(cls, paths: Iterable[Sequence[int]], size: int) -> ConflictTable:
        vertex: dict[int, int] = {}
        edge: dict[int, int] = {}
        parked: dict[int, int] = {}
        visits: dict[int, list[int]] = {}
        last = -1
        for p in paths:
            prev = -1
            for t, v in enumerate(p):
                k = t * size + v
                vertex[k] = vertex.get(k, 0) + 1
                visits.setdefault(v, []).append(t)
                if prev >= 0 and prev != v:
                    ek = ((t - 1) * size + prev) * size + v
                    edge[ek] = edge.get(ek, 0) + 1
                prev = v
            tend = len(p) - 1
            parked[p[-1]] = min(parked.get(p[-1], tend), tend)
            last = max(last, tend)
        for lst in visits.values():
            lst.sort()
        return cls(size, vertex, edge, parked, visits, last)

    def step_conflicts(self, u: int, v: int, t: int) -> int:
        """Conflicts caused by the action ``u -> v`` taken at time ``t``."""
        s = self.size
        nt = t + 1
        n = self.vertex.get(nt * s + v, 0)
        p = self.parked.get(v)
        if p is not None and nt > p:
            n += 1
        if u != v:
            n += self.edge.get((t * s + v) * s + u, 0)
        return n

    def later_visits(self, v: int, t: int) -> int:
        """Times other agents are at ``v`` strictly after ``t`` (a parked agent is hit)."""
        lst = self.visits.get(v)
        if not lst:
            return 0
        return len(lst) - bisect_left(lst, t + 1)


EMPTY_TABLE = ConflictTable(0, {}, {}, {}, {}, -1)
