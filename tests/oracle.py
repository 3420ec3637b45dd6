"""Brute-force lexicographic oracle: Dijkstra over joint states, written independently of
the planner (tuple cost vectors, layers read directly, no packing, no CBS).

A joint state is (positions, parked mask). With no constraints the transitions do not
depend on time, so the joint-state graph is finite and Dijkstra with lexicographically
compared cost vectors (non-negative, so monotone) returns the optimum or proves there is
none. :class:`JointModel` is that graph; ``tests/mo_oracle.py`` searches the same one.

A returned plan is checked here too, without the planner's ``validate_plan`` or its cost
code: :func:`plan_errors` re-derives moves and collisions pair by pair, and
:func:`path_cost` sums the layers with numpy from the cost convention (an action costs
the layer value of the cell entered; a wait may use the objective's wait cost instead).
:func:`assert_plan` adds that the reported per-robot costs are those and that the total
is their sum.
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Iterator

import numpy as np

from planner.problem import MapfProblem
from planner.result import PlanResult, Status

State = tuple[tuple[tuple[int, int], ...], int]  #: (positions, parked mask)


class JointModel:
    """The joint-state graph of a problem: start states, joint moves and their costs."""

    def __init__(self, problem: MapfProblem) -> None:
        self.grid = problem.grid
        self.objs = problem.costs.objectives
        self.starts, self.goals = tuple(problem.starts), problem.goals
        self.k = len(self.starts)
        self.full = (1 << self.k) - 1
        self.enter, self.stay = _layers(problem)

    def step_cost(self, a: tuple[int, int], b: tuple[int, int]) -> list[float]:
        table = self.stay if a == b else self.enter
        return [float(t[b[1], b[0]]) for t in table]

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


def _layers(problem: MapfProblem) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Per objective: the cost of entering each cell, and of waiting on it."""
    enter, stay = [], []
    for o in problem.costs.objectives:
        layer = np.asarray(o.layer, dtype=float)
        enter.append(layer)
        stay.append(layer if o.wait_cost is None else np.full(layer.shape, float(o.wait_cost)))
    return enter, stay


def path_cost(problem: MapfProblem, path) -> tuple[float, ...]:
    """Cost vector of one path (objective order), summed over its actions with numpy."""
    xy = np.asarray(path, dtype=int).reshape(-1, 2)
    if len(xy) < 2:
        return tuple(0.0 for _ in problem.costs.objectives)
    xs, ys = xy[1:, 0], xy[1:, 1]
    waited = np.all(xy[1:] == xy[:-1], axis=1)
    enter, stay = _layers(problem)
    return tuple(
        float(np.where(waited, s[ys, xs], e[ys, xs]).sum())
        for e, s in zip(enter, stay, strict=True)
    )


def plan_errors(problem: MapfProblem, paths) -> list[str]:
    """Why ``paths`` is not a conflict-free joint plan of ``problem`` (empty: it is one).

    Every path runs from its start to its goal by waits and 4-connected moves on free
    cells; a robot stays at its last cell for ever; no two robots are ever at one cell
    (a parked robot included) or swap along an edge.
    """
    grid = problem.grid
    plans = [[(int(c[0]), int(c[1])) for c in p] for p in paths]
    if len(plans) != problem.num_agents:
        return [f"{len(plans)} paths for {problem.num_agents} robots"]
    errors = []
    for i, p in enumerate(plans):
        if not p or p[0] != problem.starts[i] or p[-1] != problem.goals[i]:
            errors.append(
                f"robot {i}: path {p[:1]}..{p[-1:]} is not start {problem.starts[i]}"
                f" to goal {problem.goals[i]}"
            )
            continue
        for t, (a, b) in enumerate(itertools.pairwise(p)):
            if not grid.is_free(b) or abs(a[0] - b[0]) + abs(a[1] - b[1]) > 1:
                errors.append(f"robot {i}: {a} -> {b} at t={t} is not a move on the map")
    if errors:
        return errors
    end = max(len(p) for p in plans) + 1

    def at(i: int, t: int) -> tuple[int, int]:
        return plans[i][min(t, len(plans[i]) - 1)]

    for i, j in itertools.combinations(range(len(plans)), 2):
        for t in range(end):
            if at(i, t) == at(j, t):
                errors.append(f"robots {i} and {j} both at {at(i, t)} at t={t}")
            elif at(i, t) == at(j, t + 1) and at(j, t) == at(i, t + 1):
                errors.append(f"robots {i} and {j} swap {at(i, t)} and {at(j, t)} at t={t}")
    return errors


def assert_plan(problem: MapfProblem, paths, costs, total) -> None:
    """A valid joint plan whose costs are its paths' and whose total is their sum."""
    assert plan_errors(problem, paths) == []
    assert len(costs) == len(paths)
    for p, c in zip(paths, costs, strict=True):
        assert tuple(float(x) for x in c) == path_cost(problem, p), (p, c)
    n = len(problem.costs.objectives)
    assert len(total) == n
    assert tuple(float(x) for x in total) == tuple(
        sum(float(c[i]) for c in costs) for i in range(n)
    ), (total, costs)


#: every optimum the oracle proved in this test process, by what it depends on (see _key)
_OPTIMA: dict[tuple, tuple[float, ...] | None] = {}


def _key(problem: MapfProblem, order: tuple[int, ...]) -> tuple:
    """What the oracle's answer depends on: the free cells, each objective's layer and wait
    cost, the starts, the goals and the order (not the grid's or an objective's name)."""
    free = problem.grid.passable
    layers = tuple((o.layer.tobytes(), o.wait_cost) for o in problem.costs.objectives)
    return (free.shape, free.tobytes(), layers, problem.starts, problem.goals, tuple(order))


def oracle_total(problem: MapfProblem, order: tuple[int, ...]) -> tuple[float, ...] | None:
    """The lexicographic optimum's total under ``order`` (``None``: no joint plan). A pure
    function of the problem: an answer is searched once per test process and then looked up
    (tests ask it again for each weight, algorithm or configuration they run on a draw)."""
    key = _key(problem, order)
    if key not in _OPTIMA:
        _OPTIMA[key] = _search(problem, order)
    return _OPTIMA[key]


def _search(problem: MapfProblem, order: tuple[int, ...]) -> tuple[float, ...] | None:
    """Dijkstra over the joint states with lexicographically compared cost vectors."""
    model = JointModel(problem)

    def key(vec):
        return tuple(vec[i] for i in order)

    dist: dict = {}
    heap: list = []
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
    assert_plan(problem, res.paths, res.costs, res.total)
    assert tuple(float(v) for v in res.total) == expected


def coupled(problem: MapfProblem, order: tuple[int, ...]) -> bool:
    """Do the robots get in each other's way: is the joint optimum worse (under ``order``)
    than the sum of each robot's optimum alone, or is there no joint plan though each robot
    alone has one? Then no plan of independent optimal paths is conflict-free, and any
    CBS must split at least once."""
    solo = []
    for s, g in zip(problem.starts, problem.goals, strict=True):
        alone = MapfProblem(problem.grid, problem.costs, (s,), (g,))
        best = oracle_total(alone, order)
        if best is None:
            return False
        solo.append(best)
    joint = oracle_total(problem, order)
    if joint is None:
        return True
    total = [sum(v[i] for v in solo) for i in range(len(joint))]
    return tuple(joint[i] for i in order) > tuple(total[i] for i in order)
