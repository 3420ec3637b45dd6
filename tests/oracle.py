"""Brute-force lexicographic oracle: Dijkstra over joint states, written independently of
the planner (tuple cost vectors, layers read directly, no packing, no CBS).

A joint state is (positions, parked mask). With no constraints the transitions do not
depend on time, so the joint-state graph is finite and Dijkstra with lexicographically
compared cost vectors (non-negative, so monotone) returns the optimum or proves there is
none. :class:`JointModel` is that graph; ``tests/mo_oracle.py`` searches the same one.
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Iterator

from planner.problem import MapfProblem
from planner.result import PlanResult, Status
from planner.validate import validate_plan

State = tuple[tuple[tuple[int, int], ...], int]  #: (positions, parked mask)


class JointModel:
    """The joint-state graph of a problem: start states, joint moves and their costs."""

    def __init__(self, problem: MapfProblem) -> None:
        self.grid = problem.grid
        self.objs = problem.costs.objectives
        self.starts, self.goals = tuple(problem.starts), problem.goals
        self.k = len(self.starts)
        self.full = (1 << self.k) - 1

    def step_cost(self, a: tuple[int, int], b: tuple[int, int]) -> list[float]:
        wait = a == b
        vec = []
        for o in self.objs:
            if wait and o.wait_cost is not None:
                vec.append(float(o.wait_cost))
            else:
                vec.append(float(o.layer[b[1], b[0]]))
        return vec

    def moves(self, xy: tuple[int, int]) -> list[tuple[int, int]]:
        x, y = xy
        out = [xy]
        for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            nxt = (x + dx, y + dy)
            if self.grid.is_free(nxt):
                out.append(nxt)
        return out

    def parks(self, pos: tuple[tuple[int, int], ...], mask: int) -> list[int]:
        """Every mask of robots that may park for good here (at their goals), from ``mask``."""
        opts = [mask]
        for i in range(self.k):
            if not mask >> i & 1 and pos[i] == self.goals[i]:
                opts += [m | (1 << i) for m in opts]
        return opts

    def start_states(self) -> list[State]:
        return [(self.starts, m) for m in self.parks(self.starts, 0)]

    def done(self, s: State) -> bool:
        return s[1] == self.full

    def steps(self, s: State, vec: list[float]) -> Iterator[tuple[list[State], list[float]]]:
        """Collision-free joint moves from ``s`` reached at cost ``vec``: (states, cost)."""
        pos, mask = s
        k = self.k
        options = [[pos[i]] if mask >> i & 1 else self.moves(pos[i]) for i in range(k)]
        for nxt in itertools.product(*options):
            if len(set(nxt)) < k:
                continue
            if any(
                nxt[i] == pos[j] and nxt[j] == pos[i] and pos[i] != pos[j]
                for i in range(k)
                for j in range(i + 1, k)
            ):
                continue
            nvec = list(vec)
            for i in range(k):
                if not mask >> i & 1:
                    for j, c in enumerate(self.step_cost(pos[i], nxt[i])):
                        nvec[j] += c
            yield [(nxt, m) for m in self.parks(nxt, mask)], nvec


def oracle_total(problem: MapfProblem, order: tuple[int, ...]) -> tuple[float, ...] | None:
    model = JointModel(problem)

    def key(vec):
        return tuple(vec[i] for i in order)

    dist = {}
    heap = []
    cnt = itertools.count()
    zero = [0.0] * len(model.objs)
    for s in model.start_states():
        dist[s] = key(zero)
        heapq.heappush(heap, (key(zero), next(cnt), s, zero))
    while heap:
        d, _, s, vec = heapq.heappop(heap)
        if dist.get(s) != d:
            continue
        if model.done(s):
            return tuple(vec)
        for states, nvec in model.steps(s, vec):
            kd = key(nvec)
            for ns in states:
                if ns not in dist or kd < dist[ns]:
                    dist[ns] = kd
                    heapq.heappush(heap, (kd, next(cnt), ns, nvec))
    return None


def assert_oracle_optimum(problem: MapfProblem, order: tuple[int, ...], res: PlanResult) -> None:
    """``res`` is what the oracle proves: infeasible, or optimal, valid, with its total."""
    expected = oracle_total(problem, order)
    assert res.status is not Status.TIMEOUT, res.stats
    if expected is None:
        assert res.status is Status.INFEASIBLE
        return
    assert res.status is Status.OPTIMAL
    assert validate_plan(problem, res.paths, res.costs) == []
    assert tuple(float(v) for v in res.total) == expected
