"""LCBS: lexicographic Conflict-Based Search (paper Alg. 4).

Paper notation -> code
----------------------
* Constraint tree (CT) node ``N = (N.constraints, N.solution, N.cost)``: :class:`_Node`
  with per-agent persistent constraint lists, paths (cells) and packed cost vectors.
* ``N.cost = sum_i c(pi_i)``: ``_Node.total``, the packed sum of the agents' vectors; the
  OPEN list pops the lexicographically smallest (ties: fewest conflicts, then FIFO).
* ``LowLevel(a_i, C_i)``: :func:`planner.lastar.plan_single` (LA*) or, for a merged
  meta-agent, :func:`planner.meta_agent.plan_joint`.
* Conflicts: vertex ``(a_i, a_j, v, t)``, swap-edge ``(a_i, a_j, u, v, t)``, and target (a
  robot parked at its goal is hit by another, Li et al. AAAI 2020).

Guarantee
---------
Returns a conflict-free joint plan whose summed cost vector is lexicographically minimal
under ``order`` (status ``optimal``), or proves that none exists (``infeasible``), or stops
at the deadline or expansion budget (``timeout``, with the best proven lower bound). The
search is deterministic for the same input.

Termination with zero-cost objectives: every CT node's cost is a lower bound of its
subtree, so best-first order gives optimality; finiteness comes from meta-agent merging
(see :mod:`planner.meta_agent`): a pair of (meta-)agents that conflicts
``merge_threshold`` times on one branch is merged and planned jointly, so every branch is
finite; LA* itself is finite because time collapses past the last constraint. No horizon
is needed; a user-set ``horizon`` is honoured and reported (``horizon_limited``).

Speed-ups (measured in ``bench/``): conflict prioritisation by cardinality, found by
evaluating the children of the first ``lookahead`` conflicts (ICBS, Boyarski et al. 2015);
bypassing (Boyarski et al. 2015); target reasoning with range/length constraints; a
conflict-avoidance table in the low level; cached exact heuristics; packed integer costs.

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
>>> lcbs(p, order=(1, 0)).total   # coral first: go around the bottom
(7, 0)
>>> lcbs(p, order=(0, 1)).total   # time first: straight through the coral
(3, 2)
"""

from __future__ import annotations

import heapq
import itertools
import time
from collections.abc import Sequence
from dataclasses import dataclass

from planner.budget import Budget, BudgetExceeded
from planner.constraints import AgentConstraints, Constraint, ConflictTable, Kind
from planner.lastar import LowLevelEnv, SinglePath, plan_single
from planner.meta_agent import path_cost, plan_joint
from planner.problem import MapfProblem
from planner.result import PlanResult, SearchStats, Status, StopReason

ConsList = tuple[Constraint, "ConsList"] | None


@dataclass(frozen=True)
class LcbsConfig:
    """Tuning knobs; the defaults are what ``bench/`` measured best."""

    merge_threshold: int = 12
    lookahead: int = 4
    bypass: bool = True
    target_reasoning: bool = True
    horizon: int | None = None


@dataclass(frozen=True)
class Conflict:
    kind: Kind  #: VERTEX, EDGE, or RANGE for a target conflict
    a: int
    b: int
    t: int
    v: int
    u: int = -1  #: EDGE: ``a`` moves ``u -> v`` while ``b`` moves ``v -> u``


class _Node:
    __slots__ = ("cons", "paths", "costs", "total", "groups", "pairs", "conflicts")

    def __init__(
        self,
        cons: tuple[ConsList, ...],
        paths: tuple[tuple[int, ...], ...],
        costs: tuple[int, ...],
        groups: tuple[int, ...],
        pairs: dict[tuple[int, int], int],
        conflicts: list[Conflict],
    ) -> None:
        self.cons = cons
        self.paths = paths
        self.costs = costs
        self.total = sum(costs)
        self.groups = groups
        self.pairs = pairs
        self.conflicts = conflicts


def lcbs(
    problem: MapfProblem,
    order: Sequence[int] | None = None,
    *,
    time_limit: float | None = None,
    max_expansions: int | None = None,
    config: LcbsConfig | None = None,
) -> PlanResult:
    """Lexicographically optimal conflict-free joint plan (see module docstring)."""
    return _Solver(problem, order, time_limit, max_expansions, config or LcbsConfig()).run()


def cbs(
    problem: MapfProblem,
    *,
    time_limit: float | None = None,
    max_expansions: int | None = None,
    config: LcbsConfig | None = None,
) -> PlanResult:
    """Standard sum-of-costs CBS: LCBS on the problem's first objective alone."""
    from planner.costs import CostModel

    first = problem.costs.objectives[0]
    single = MapfProblem(
        problem.grid, CostModel(problem.grid, (first,)), problem.starts, problem.goals
    )
    res = lcbs(
        single, (0,), time_limit=time_limit, max_expansions=max_expansions, config=config
    )
    return PlanResult(**{**res.__dict__, "algorithm": "cbs"})


class _Solver:
    def __init__(
        self,
        problem: MapfProblem,
        order: Sequence[int] | None,
        time_limit: float | None,
        max_expansions: int | None,
        config: LcbsConfig,
    ) -> None:
        self.problem = problem
        self.order = problem.costs.order(order)
        self.config = config
        self.budget = Budget(time_limit, max_expansions)
        self.env = LowLevelEnv(problem.grid, self.order, problem.costs, config.horizon)
        self.size = problem.grid.size
        self.starts = problem.start_cells
        self.goals = problem.goal_cells
        self.k = problem.num_agents
        self.goal_owner = {g: i for i, g in enumerate(self.goals)}
        self.seq = itertools.count()
        self.stats = dict(
            ct_expanded=0,
            ct_generated=0,
            low_level_searches=0,
            bypasses=0,
            merges=0,
            cardinal_conflicts=0,
            semi_cardinal_conflicts=0,
            target_conflicts=0,
        )
        self.t0 = time.perf_counter()

    # -- entry point ----------------------------------------------------------------------
    def run(self) -> PlanResult:
        open_: list[tuple[int, int, int, _Node]] = []
        try:
            root = self._root()
            if root is None:
                return self._result(Status.INFEASIBLE, StopReason.EXHAUSTED)
            self._push(open_, root)
            while open_:
                node = heapq.heappop(open_)[3]
                self.stats["ct_expanded"] += 1
                self.budget.check()
                if not node.conflicts:
                    return self._result(Status.OPTIMAL, StopReason.SOLVED, node, node.total)
                for child in self._expand(node):
                    self._push(open_, child)
            return self._result(Status.INFEASIBLE, StopReason.EXHAUSTED)
        except BudgetExceeded as exc:
            bound = open_[0][0] if open_ else None
            return self._result(Status.TIMEOUT, exc.reason, None, bound)

    def _push(self, open_: list[tuple[int, int, int, _Node]], node: _Node) -> None:
        self.stats["ct_generated"] += 1
        heapq.heappush(open_, (node.total, len(node.conflicts), next(self.seq), node))

    # -- nodes ----------------------------------------------------------------------------
    def _root(self) -> _Node | None:
        paths: list[tuple[int, ...]] = []
        for i in range(self.k):
            table = ConflictTable.build(paths, self.size)
            sp = self._plan_single(i, None, table)
            if sp is None:
                return None
            paths.append(sp.cells)
        cons: tuple[ConsList, ...] = (None,) * self.k
        return self._make(cons, tuple(paths), tuple(range(self.k)), {})

    def _make(
        self,
        cons: tuple[ConsList, ...],
        paths: tuple[tuple[int, ...], ...],
        groups: tuple[int, ...],
        pairs: dict[tuple[int, int], int],
    ) -> _Node:
        costs = tuple(path_cost(self.env, p) for p in paths)
        return _Node(cons, paths, costs, groups, pairs, self._conflicts(paths, groups))

    def _conflicts(
        self, paths: tuple[tuple[int, ...], ...], groups: tuple[int, ...]
    ) -> list[Conflict]:
        size = self.size
        occ: dict[int, int] = {}
        moves: dict[int, int] = {}
        out: list[Conflict] = []
        ends = [len(p) - 1 for p in paths]
        owner = self.goal_owner
        for b, p in enumerate(paths):
            gb = groups[b]
            prev = -1
            for t, v in enumerate(p):
                a = owner.get(v)
                if a is not None and a != b and t >= ends[a] and groups[a] != gb:
                    out.append(Conflict(Kind.RANGE, a, b, t, v))
                else:
                    key = t * size + v
                    o = occ.get(key)
                    if o is None:
                        occ[key] = b
                    elif groups[o] != gb:
                        out.append(Conflict(Kind.VERTEX, o, b, t, v))
                if prev >= 0 and prev != v:
                    ek = ((t - 1) * size + prev) * size + v
                    rk = ((t - 1) * size + v) * size + prev
                    o = moves.get(rk)
                    if o is not None and groups[o] != gb:
                        out.append(Conflict(Kind.EDGE, o, b, t - 1, prev, v))
                    moves[ek] = b
                prev = v
        return out

    # -- low level ------------------------------------------------------------------------
    def _compiled(self, agent: int, cl: ConsList) -> AgentConstraints:
        items = []
        while cl is not None:
            items.append(cl[0])
            cl = cl[1]
        return AgentConstraints.compile(items, self.size, self.goals[agent])

    def _plan_single(self, agent: int, cl: ConsList, table: ConflictTable) -> SinglePath | None:
        self.stats["low_level_searches"] += 1
        return plan_single(
            self.env, self.starts[agent], self.goals[agent], self._compiled(agent, cl),
            table, self.budget,
        )

    def _replan_group(
        self, node: _Node, cons: tuple[ConsList, ...], groups: tuple[int, ...], gid: int
    ) -> tuple[tuple[int, ...], ...] | None:
        """New paths for every agent after replanning group ``gid`` under ``cons``."""
        members = [i for i in range(self.k) if groups[i] == gid]
        others = [node.paths[i] for i in range(self.k) if groups[i] != gid]
        table = ConflictTable.build(others, self.size)
        paths = list(node.paths)
        if len(members) == 1:
            sp = self._plan_single(members[0], cons[members[0]], table)
            if sp is None:
                return None
            paths[members[0]] = sp.cells
        else:
            self.stats["low_level_searches"] += 1
            res = plan_joint(
                self.env,
                [self.starts[i] for i in members],
                [self.goals[i] for i in members],
                [self._compiled(i, cons[i]) for i in members],
                table,
                self.budget,
            )
            if res is None:
                return None
            for i, sp in zip(members, res, strict=True):
                paths[i] = sp.cells
        return tuple(paths)

    # -- expansion ------------------------------------------------------------------------
    def _split(self, c: Conflict) -> tuple[Constraint, Constraint]:
        if c.kind is Kind.VERTEX:
            return Constraint(Kind.VERTEX, c.a, c.t, c.v), Constraint(Kind.VERTEX, c.b, c.t, c.v)
        if c.kind is Kind.EDGE:
            return (
                Constraint(Kind.EDGE, c.a, c.t, c.v, c.u),
                Constraint(Kind.EDGE, c.b, c.t, c.u, c.v),
            )
        # target conflict: a is parked at its goal c.v, b is there at time c.t
        if self.config.target_reasoning:
            return Constraint(Kind.LENGTH, c.a, c.t), Constraint(Kind.RANGE, c.b, c.t, c.v)
        return Constraint(Kind.VERTEX, c.a, c.t, c.v), Constraint(Kind.VERTEX, c.b, c.t, c.v)

    def _child(self, node: _Node, con: Constraint) -> _Node | None:
        cons = list(node.cons)
        cons[con.agent] = (con, cons[con.agent])
        tcons = tuple(cons)
        gid = node.groups[con.agent]
        paths = self._replan_group(node, tcons, node.groups, gid)
        if paths is None:
            return None
        return self._make(tcons, paths, node.groups, node.pairs)

    def _group_cost(self, node: _Node, gid: int) -> int:
        return sum(c for c, g in zip(node.costs, node.groups, strict=True) if g == gid)

    def _expand(self, node: _Node) -> list[_Node]:
        """Children of ``node`` (bypassing and merging may replace it by one node)."""
        cfg = self.config
        while True:
            chosen: tuple[Conflict, list[_Node | None]] | None = None
            semi: tuple[Conflict, list[_Node | None]] | None = None
            first: tuple[Conflict, list[_Node | None]] | None = None
            bypass: _Node | None = None
            ordered = sorted(node.conflicts, key=lambda c: (c.t, c.kind is not Kind.RANGE))
            for c in ordered[: max(1, cfg.lookahead)]:
                ga, gb = node.groups[c.a], node.groups[c.b]
                pk = (min(ga, gb), max(ga, gb))
                if node.pairs.get(pk, 0) + 1 >= cfg.merge_threshold:
                    merged = self._merge(node, ga, gb)
                    return [] if merged is None else [merged]
                kids = [self._child(node, con) for con in self._split(c)]
                incs = 0
                for kid, g in zip(kids, (ga, gb), strict=True):
                    if kid is None or self._group_cost(kid, g) > self._group_cost(node, g):
                        incs += 1
                    elif (
                        cfg.bypass
                        and kid.total == node.total
                        and len(kid.conflicts) < len(node.conflicts)
                    ):
                        bypass = kid
                        break
                if bypass is not None:
                    break
                entry = (c, kids)
                if first is None:
                    first = entry
                if incs == 2:
                    chosen = entry
                    self.stats["cardinal_conflicts"] += 1
                    break
                if incs == 1 and semi is None:
                    semi = entry
            if bypass is not None:
                self.stats["bypasses"] += 1
                node = _Node(
                    node.cons, bypass.paths, bypass.costs, node.groups, node.pairs,
                    bypass.conflicts,
                )
                if not node.conflicts:
                    return [node]
                continue
            if chosen is None:
                chosen = semi if semi is not None else first
                if semi is not None:
                    self.stats["semi_cardinal_conflicts"] += 1
            assert chosen is not None
            c, kids = chosen
            if c.kind is Kind.RANGE:
                self.stats["target_conflicts"] += 1
            ga, gb = node.groups[c.a], node.groups[c.b]
            pk = (min(ga, gb), max(ga, gb))
            out = []
            for kid in kids:
                if kid is None:
                    continue
                pairs = dict(node.pairs)
                pairs[pk] = pairs.get(pk, 0) + 1
                kid.pairs = pairs
                out.append(kid)
            return out

    def _merge(self, node: _Node, ga: int, gb: int) -> _Node | None:
        """Merge groups ``ga`` and ``gb`` into one meta-agent and replan it jointly."""
        self.stats["merges"] += 1
        new = min(ga, gb)
        groups = tuple(new if g in (ga, gb) else g for g in node.groups)
        pairs: dict[tuple[int, int], int] = {}
        for (x, y), n in node.pairs.items():
            x2 = new if x in (ga, gb) else x
            y2 = new if y in (ga, gb) else y
            if x2 != y2:
                key = (min(x2, y2), max(x2, y2))
                pairs[key] = pairs.get(key, 0) + n
        paths = self._replan_group(node, node.cons, groups, new)
        if paths is None:  # no joint plan under these constraints: the subtree is empty
            return None
        return self._make(node.cons, paths, groups, pairs)

    # -- result ---------------------------------------------------------------------------
    def _result(
        self,
        status: Status,
        reason: StopReason,
        node: _Node | None = None,
        bound: int | None = None,
    ) -> PlanResult:
        cm = self.problem.costs
        pk = self.env.packing
        stats = SearchStats(
            seconds=time.perf_counter() - self.t0,
            low_level_expansions=self.budget.expansions,
            **self.stats,
        )
        common = dict(
            status=status,
            reason=reason,
            order=self.order.ranks,
            objective_names=cm.names,
            horizon=self.config.horizon,
            horizon_limited=self.env.horizon_hits > 0,
            stats=stats,
            lower_bound=None if bound is None else cm.to_units(pk.unpack(bound)),
        )
        if node is None:
            return PlanResult(**common)  # type: ignore[arg-type]
        grid = self.problem.grid
        paths = tuple(tuple(grid.xy(c) for c in p) for p in node.paths)
        vecs = [pk.unpack(c) for c in node.costs]
        total = tuple(sum(v[i] for v in vecs) for i in range(cm.n))
        return PlanResult(
            paths=paths,
            costs=tuple(cm.to_units(v) for v in vecs),
            total=cm.to_units(total),
            **common,  # type: ignore[arg-type]
        )
