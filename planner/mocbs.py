"""MO-CBS: multi-objective Conflict-Based Search (Ren, Rathinam, Choset, ICRA 2021).

Paper notation -> code
----------------------
* Cost vectors ``g = (C_1, .., C_n)`` of paths and joint plans: tuples of quantised
  integers in objective order (:attr:`planner.costs.CostModel.move` / ``wait``); the cost
  convention is the one of :mod:`planner.costs`.
* Dominance ``a <= b`` (``a`` weakly dominates ``b``): :func:`dominates` /
  :func:`weakly_dominates`, componentwise.
* Low level: :func:`pareto_paths`, NAMOA*-style multi-objective A* over ``(cell, time)``
  for one agent under its constraints; a label is pruned when a label of the same
  ``(cell, time)`` or a found goal label weakly dominates it. Heuristic: per objective the
  exact static cost-to-go (consistent componentwise). Past ``T = last constraint time + 1``
  nothing depends on time any more, so states ``(v, t >= T)`` are merged into ``(v, T)``
  exactly as in LA* (:mod:`planner.lastar`); the state space is finite.
* High level: every root node is one combination of the agents' individual Pareto-optimal
  paths (the product of the Pareto sets); a node is split on its earliest conflict (vertex,
  swap, or target, resolved as in LCBS) and the constrained agent's Pareto set under the
  new constraints gives one child per path. OPEN pops the lexicographically smallest joint
  vector under ``order``; a node weakly dominated by a found solution is pruned
  ("filtering"), a conflict-free node is a solution.

Guarantee
---------
Node vectors bound their subtrees from below componentwise and OPEN is popped in a linear
extension of dominance, so every solution found is Pareto-optimal and, when OPEN empties,
``frontier`` holds one plan per Pareto-optimal joint vector. In particular the first
solution found is the lexicographic minimum under ``order``: ``result.paths``/``total``.
The search is finite when every objective is strictly positive on every action and the
instance is feasible; otherwise (zero-cost plateaus, infeasible instances) it may only
stop at its budget: deadline or expansions (low-level expansions plus generated
constraint-tree nodes), status ``timeout`` with the solutions found so
far in ``frontier`` (each Pareto-optimal) and ``complete = False``.

Example
-------
>>> import numpy as np
>>> from planner.grid import Grid
>>> from planner.costs import CostModel, Objective
>>> from planner.problem import MapfProblem
>>> g = Grid.from_strings(["....", ".@@.", "...."])
>>> coral = np.zeros((3, 4)); coral[0, 1:3] = 1
>>> cm = CostModel(g, (Objective("time", np.ones((3, 4))), Objective("coral", coral)))
>>> p = MapfProblem(g, cm, starts=((0, 0),), goals=((3, 0),))
>>> r = mocbs(p, order=(1, 0))
>>> r.frontier, r.result.total
(((3, 2), (7, 0)), (7, 0))
"""

from __future__ import annotations

import heapq
import itertools
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

from planner.budget import Budget, BudgetExceeded
from planner.constraints import AgentConstraints, Constraint, Kind
from planner.costs import CostModel, LexOrder, Number
from planner.grid import XY
from planner.lastar import CHECK_EVERY, backward_dijkstra
from planner.problem import MapfProblem
from planner.result import PlanResult, SearchStats, Status, StopReason

Vec = tuple[int, ...]


def weakly_dominates(a: Sequence[Number], b: Sequence[Number]) -> bool:
    """``a <= b`` componentwise."""
    return all(x <= y for x, y in zip(a, b, strict=True))


def dominates(a: Sequence[Number], b: Sequence[Number]) -> bool:
    """``a <= b`` componentwise and ``a != b``."""
    return weakly_dominates(a, b) and tuple(a) != tuple(b)


def non_dominated(vecs: Sequence[Sequence[Number]]) -> list[tuple[Number, ...]]:
    """The distinct vectors of ``vecs`` that no other vector dominates (input order)."""
    out: list[tuple[Number, ...]] = []
    uniq = list(dict.fromkeys(tuple(v) for v in vecs))
    for v in uniq:
        if not any(dominates(w, v) for w in uniq):
            out.append(v)
    return out


@dataclass(frozen=True)
class FrontierEntry:
    """One Pareto-optimal joint plan: its total, per-robot costs and paths (units, (x, y))."""

    total: tuple[Number, ...]
    costs: tuple[tuple[Number, ...], ...]
    paths: tuple[tuple[XY, ...], ...]


@dataclass(frozen=True)
class MoPlanResult:
    """A multi-objective search result.

    ``result`` is the lexicographic minimum of the frontier under the requested order, as a
    :class:`planner.result.PlanResult` (the same type LCBS returns); ``entries`` lists one plan
    per Pareto-optimal vector found, ``complete`` says whether the frontier is the whole one.
    """

    result: PlanResult
    entries: tuple[FrontierEntry, ...]
    complete: bool

    @property
    def frontier(self) -> tuple[tuple[Number, ...], ...]:
        """The Pareto-optimal joint total vectors, lexicographically sorted (objective order)."""
        return tuple(sorted(e.total for e in self.entries))


# -- low level ----------------------------------------------------------------------------
@dataclass(eq=False)
class MoEnv:
    """Per-problem data of the multi-objective low level: costs and cached heuristics."""

    costs: CostModel
    order: LexOrder

    def __post_init__(self) -> None:
        self._h: dict[int, list[Vec | None]] = {}

    def heuristic(self, goal: int) -> list[Vec | None]:
        """Per objective, the exact static cost-to-go to ``goal`` (``None``: unreachable)."""
        h = self._h.get(goal)
        if h is None:
            cm = self.costs
            per = [backward_dijkstra(cm.grid.neighbors, cm.move[i], goal) for i in range(cm.n)]
            h = [
                None if per[0][c] is None else tuple(int(p[c]) for p in per)  # type: ignore[arg-type]
                for c in range(cm.grid.size)
            ]
            self._h[goal] = h
        return h


class _Label:
    __slots__ = ("g", "cell", "t", "parent", "alive")

    def __init__(self, g: Vec, cell: int, t: int, parent: _Label | None) -> None:
        self.g = g
        self.cell = cell
        self.t = t
        self.parent = parent
        self.alive = True


def pareto_paths(
    env: MoEnv,
    start: int,
    goal: int,
    cons: AgentConstraints,
    budget: Budget | None = None,
) -> list[tuple[Vec, tuple[int, ...]]]:
    """All Pareto-optimal ``(cost vector, cells)`` of one agent under ``cons``.

    One path per Pareto-optimal vector, in increasing lexicographic order under
    ``env.order`` (ties between equal vectors go to the shorter path). Empty when no path
    exists. Raises :class:`planner.budget.BudgetExceeded` when ``budget`` runs out.
    """
    cm = env.costs
    grid = cm.grid
    size = grid.size
    n = cm.n
    h = env.heuristic(goal)
    if h[start] is None:
        return []
    if start in cons.ranges and cons.ranges[start] <= 0:
        return []
    ranks = env.order.ranks
    move = [tuple(cm.move[i][c] for i in range(n)) for c in range(size)]
    wait = [tuple(cm.wait[i][c] for i in range(n)) for c in range(size)]
    nbrs = grid.neighbors
    t_stat = cons.last_time + 1
    goal_ok = goal not in cons.ranges
    labels: dict[int, list[_Label]] = {}
    sols: list[tuple[Vec, _Label]] = []
    seq = itertools.count()
    zero = (0,) * n
    root = _Label(zero, start, 0, None)
    labels[start] = [root]
    h0 = h[start]
    assert h0 is not None
    # (lex key of f, time, seq, terminal?, label)
    heap: list[tuple[Vec, int, int, bool, _Label]] = [
        (tuple(h0[i] for i in ranks), 0, next(seq), False, root)
    ]
    expanded = 0
    while heap:
        _, _, _, terminal, lab = heapq.heappop(heap)
        if not lab.alive:
            continue
        g = lab.g
        if any(weakly_dominates(s, g) for s, _ in sols):
            continue
        if terminal:
            sols.append((g, lab))
            continue
        expanded += 1
        if budget is not None and expanded % CHECK_EVERY == 0:
            budget.charge(CHECK_EVERY)
            expanded = 0
        v, t = lab.cell, lab.t
        if v == goal and goal_ok and cons.may_finish(goal, t):
            heapq.heappush(heap, (tuple(g[i] for i in ranks), t, next(seq), True, lab))
        nt = t + 1
        kt = (nt if nt < t_stat else t_stat) * size
        for u in (*nbrs[v], v):
            if cons.blocked(v, u, t):
                continue
            hu = h[u]
            if hu is None:
                continue
            step = wait[v] if u == v else move[u]
            ng = tuple(a + b for a, b in zip(g, step, strict=True))
            nf = tuple(a + b for a, b in zip(ng, hu, strict=True))
            if any(weakly_dominates(s, nf) for s, _ in sols):
                continue
            key = kt + u
            here = labels.get(key)
            if here is None:
                here = []
                labels[key] = here
            if any(weakly_dominates(o.g, ng) for o in here):
                continue
            keep = []
            for o in here:
                if weakly_dominates(ng, o.g):
                    o.alive = False
                else:
                    keep.append(o)
            nl = _Label(ng, u, nt, lab)
            keep.append(nl)
            labels[key] = keep
            heapq.heappush(heap, (tuple(nf[i] for i in ranks), nt, next(seq), False, nl))
    if budget is not None:
        budget.charge(expanded)
    out = []
    for vec, lab in sols:
        cells = []
        cur: _Label | None = lab
        while cur is not None:
            cells.append(cur.cell)
            cur = cur.parent
        cells.reverse()
        out.append((vec, tuple(cells)))
    return out


# -- high level ---------------------------------------------------------------------------
@dataclass(frozen=True)
class _Node:
    cons: tuple[tuple[Constraint, ...], ...]
    paths: tuple[tuple[int, ...], ...]
    vecs: tuple[Vec, ...]
    total: Vec


def first_conflict(
    paths: Sequence[Sequence[int]], goals: Sequence[int], size: int
) -> tuple[Constraint, Constraint] | None:
    """The two constraints that resolve the earliest conflict of ``paths`` (``None``: none).

    Vertex and swap conflicts split into vertex / edge constraints; a robot meeting another
    one parked at its goal (target conflict) splits into "the parked robot arrives later"
    (LENGTH) and "the other robot never is there from then on" (RANGE), as in LCBS.
    """
    return scan_conflicts(paths, goals, size)[0]


def scan_conflicts(
    paths: Sequence[Sequence[int]], goals: Sequence[int], size: int
) -> tuple[tuple[Constraint, Constraint] | None, int]:
    """The split of the earliest conflict (see :func:`first_conflict`) and the conflict count.

    Linear in ``horizon * agents``: occupancy and moves per time step go into dicts.
    """
    del size  # cells are compared directly
    k = len(paths)
    horizon = max(len(p) for p in paths)
    ends = [len(p) - 1 for p in paths]
    owner = {g: i for i, g in enumerate(goals)}
    first: tuple[int, tuple[Constraint, Constraint]] | None = None
    count = 0
    for t in range(horizon):
        seen: dict[int, int] = {}
        moves: dict[tuple[int, int], int] = {}
        for i in range(k):
            p = paths[i]
            v = p[t] if t < len(p) else p[-1]
            j = seen.get(v)
            if j is None:
                seen[v] = i
            else:
                count += 1
                if first is None:
                    a = owner.get(v)
                    if a is not None and a in (i, j) and t >= ends[a]:
                        b = j if a == i else i
                        split = (Constraint(Kind.LENGTH, a, t), Constraint(Kind.RANGE, b, t, v))
                    else:
                        split = (Constraint(Kind.VERTEX, j, t, v), Constraint(Kind.VERTEX, i, t, v))
                    first = (t, split)
            if t + 1 < len(p):
                u = p[t + 1]
                if u != v:
                    other = moves.get((u, v))
                    if other is not None:
                        count += 1
                        if first is None:
                            first = (
                                t,
                                (
                                    Constraint(Kind.EDGE, other, t, v, u),
                                    Constraint(Kind.EDGE, i, t, u, v),
                                ),
                            )
                    moves[(v, u)] = i
    return (None if first is None else first[1]), count


class _Search:
    """Shared by MO-CBS and BB-MO-CBS: the constraint-tree machinery and the result."""

    algorithm = "mocbs"

    def __init__(
        self,
        problem: MapfProblem,
        order: Sequence[int] | None,
        time_limit: float | None,
        max_expansions: int | None,
    ) -> None:
        self.problem = problem
        self.cm = problem.costs
        self.order = self.cm.order(order)
        self.env = MoEnv(self.cm, self.order)
        self.budget = Budget(time_limit, max_expansions)
        self.size = problem.grid.size
        self.starts = problem.start_cells
        self.goals = problem.goal_cells
        self.k = problem.num_agents
        self.cache: dict[tuple[int, tuple[Constraint, ...]], list[tuple[Vec, tuple[int, ...]]]] = {}
        self.seq = itertools.count()
        self.sols: list[_Node] = []
        self.stats = dict(ct_expanded=0, ct_generated=0, low_level_searches=0)
        self.t0 = time.perf_counter()

    def key(self, vec: Vec) -> Vec:
        return tuple(vec[i] for i in self.order.ranks)

    def pareto(self, agent: int, cons: tuple[Constraint, ...]) -> list[tuple[Vec, tuple[int, ...]]]:
        ck = (agent, cons)
        hit = self.cache.get(ck)
        if hit is None:
            self.stats["low_level_searches"] += 1
            compiled = AgentConstraints.compile(cons, self.size, self.goals[agent])
            hit = pareto_paths(
                self.env, self.starts[agent], self.goals[agent], compiled, self.budget
            )
            self.cache[ck] = hit
        return hit

    def filtered(self, vec: Vec) -> bool:
        return any(weakly_dominates(s.total, vec) for s in self.sols)

    def push(self, open_: list[tuple[Vec, int, int, _Node]], node: _Node) -> None:
        """OPEN order: lexicographic vector, then fewest conflicts (still a linear
        extension of dominance, so every guarantee holds), then FIFO."""
        self.stats["ct_generated"] += 1
        self.budget.charge(1)  # a generated CT node counts as one expansion of the budget
        _, conflicts = scan_conflicts(node.paths, self.goals, self.size)
        heapq.heappush(open_, (self.key(node.total), conflicts, next(self.seq), node))

    def children(self, node: _Node, con: Constraint) -> Iterator[_Node]:
        a = con.agent
        cons = list(node.cons)
        cons[a] = (*cons[a], con)
        ct = tuple(cons)
        for vec, cells in self.pareto(a, ct[a]):
            total = tuple(x - y + z for x, y, z in zip(node.total, node.vecs[a], vec, strict=True))
            if self.filtered(total):
                continue
            paths = list(node.paths)
            paths[a] = cells
            vecs = list(node.vecs)
            vecs[a] = vec
            yield _Node(ct, tuple(paths), tuple(vecs), total)

    def make(
        self, cons: tuple[tuple[Constraint, ...], ...], picks: Sequence[tuple[Vec, tuple[int, ...]]]
    ) -> _Node:
        vecs = tuple(v for v, _ in picks)
        total = tuple(sum(v[i] for v in vecs) for i in range(self.cm.n))
        return _Node(cons, tuple(c for _, c in picks), vecs, total)

    def roots(self, sets: list[list[tuple[Vec, tuple[int, ...]]]]) -> Iterator[_Node]:
        empty: tuple[tuple[Constraint, ...], ...] = tuple(() for _ in range(self.k))
        for combo in itertools.product(*sets):
            yield self.make(empty, combo)

    def run(self) -> MoPlanResult:
        try:
            complete = self.search()
            reason = StopReason.SOLVED if self.sols else StopReason.EXHAUSTED
        except BudgetExceeded as exc:
            complete = False
            reason = exc.reason
        return self.result(complete, reason)

    def search(self) -> bool:
        """Run to completion; True when the frontier found is the whole one."""
        sets = [self.pareto(i, ()) for i in range(self.k)]
        if any(not s for s in sets):
            return True
        open_: list[tuple[Vec, int, int, _Node]] = []
        for r in self.roots(sets):
            self.push(open_, r)
        while open_:
            _, _, _, node = heapq.heappop(open_)
            self.stats["ct_expanded"] += 1
            self.budget.check()
            if self.filtered(node.total):
                continue
            split = first_conflict(node.paths, self.goals, self.size)
            if split is None:
                self.sols.append(node)
                if self.enough():
                    return False
                continue
            for con in split:
                for kid in self.children(node, con):
                    self.push(open_, kid)
        return True

    def enough(self) -> bool:
        """Stop early (BB-MO-CBS-k: after k solutions)."""
        return False

    def entry(self, node: _Node) -> FrontierEntry:
        grid = self.problem.grid
        return FrontierEntry(
            total=self.cm.to_units(node.total),
            costs=tuple(self.cm.to_units(v) for v in node.vecs),
            paths=tuple(tuple(grid.xy(c) for c in p) for p in node.paths),
        )

    def result(self, complete: bool, reason: StopReason) -> MoPlanResult:
        stats = SearchStats(
            seconds=time.perf_counter() - self.t0,
            low_level_expansions=self.budget.expansions,
            **self.stats,
        )
        common = dict(
            reason=reason,
            order=self.order.ranks,
            objective_names=self.cm.names,
            stats=stats,
            algorithm=self.algorithm,
        )
        entries = tuple(self.entry(s) for s in self.sols)
        best = min(self.sols, key=lambda s: self.key(s.total), default=None)
        if best is not None and self.solved(complete):
            e = self.entry(best)
            res = PlanResult(
                status=Status.OPTIMAL,
                paths=e.paths,
                costs=e.costs,
                total=e.total,
                lower_bound=e.total,
                **common,  # type: ignore[arg-type]
            )
        elif complete:
            res = PlanResult(status=Status.INFEASIBLE, **common)  # type: ignore[arg-type]
        else:
            res = PlanResult(status=Status.TIMEOUT, **common)  # type: ignore[arg-type]
        return MoPlanResult(res, entries, complete)

    def solved(self, complete: bool) -> bool:
        """MO-CBS answers only with the whole frontier."""
        return complete


def mocbs(
    problem: MapfProblem,
    order: Sequence[int] | None = None,
    *,
    time_limit: float | None = None,
    max_expansions: int | None = None,
) -> MoPlanResult:
    """The Pareto frontier of joint plans and its lexicographic minimum under ``order``."""
    return _Search(problem, order, time_limit, max_expansions).run()
