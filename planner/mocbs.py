"""MO-CBS: multi-objective Conflict-Based Search (Ren, Rathinam, Choset, ICRA 2021),
made finite on zero-cost plateaus by meta-agent merging (MA-CBS, Sharon et al. 2012).

Paper notation -> code
----------------------
* Cost vectors ``g = (C_1, .., C_n)`` of paths and joint plans: tuples of quantised
  integers in objective order (:attr:`planner.costs.CostModel.move` / ``wait``); the cost
  convention is the one of :mod:`planner.costs`. Inside the low levels a vector is one
  integer (:class:`MoEnv`): ``+`` adds, ``<`` is the lexicographic order, and a guard-bit
  test is componentwise dominance.
* Dominance ``a <= b`` (``a`` weakly dominates ``b``): :func:`dominates` /
  :func:`weakly_dominates`, componentwise.
* Low level: :func:`pareto_paths`, NAMOA*-style multi-objective A* over ``(cell, time)``
  for one agent under its constraints; a label is pruned when a label of the same
  ``(cell, time)`` or a found goal label weakly dominates it. Heuristic: per objective the
  exact static cost-to-go (consistent componentwise). Past ``T = last constraint time + 1``
  nothing depends on time any more, so states ``(v, t >= T)`` are merged into ``(v, T)``
  exactly as in LA* (:mod:`planner.lastar`); the state space is finite.
* Meta-agent low level (not in the MO-CBS paper): :func:`pareto_joint`, the same
  multi-objective A* over the *joint* states ``(positions, parked mask, time)`` of a group
  of agents under their constraints, internally conflict-free; one joint plan per
  Pareto-optimal vector of the group's summed costs.
* High level: every root node is one combination of the agents' individual Pareto-optimal
  paths (the product of the Pareto sets); a node is split on its earliest conflict (vertex,
  swap, or target, resolved as in LCBS) and the constrained (meta-)agent's Pareto set under
  the new constraints gives one child per plan. OPEN pops the lexicographically smallest
  joint vector under ``order`` (ties: fewest conflicts, then FIFO); a node weakly
  dominated by a found solution is pruned ("filtering"), a conflict-free node is a
  solution.
* Merging (MA-CBS's conflict matrix): the search counts, over the whole tree, the splits
  between every two groups. When the groups of a node's earliest conflict have been split
  ``merge_threshold - 1`` times, the node is not split: the two are merged into one
  meta-agent, the constraints between them are dropped (they become internal, as in
  MA-CBS), and the node gets one child per Pareto-optimal joint plan of the merged group
  (:func:`pareto_joint`) under the remaining constraints. The joint searches of merges on
  different branches with the same outside constraints are one cached search.

Guarantee
---------
Every solution found is Pareto-optimal and, when OPEN empties (``complete``), ``frontier``
holds one plan per Pareto-optimal joint vector; an empty complete frontier proves the
instance infeasible. In particular the first solution found is the lexicographic minimum
under ``order``: ``result.paths``/``total``. Proof sketch: call a node a *cover* of a
conflict-free plan ``pi`` when ``pi`` satisfies the node's constraints and every group's
summed vector is ``<=`` ``pi``'s summed vector on that group. Some root covers ``pi``, and
a cover that is split or merged has a child that covers ``pi`` (``pi`` satisfies one side
of a split, and after a merge fewer constraints; the new Pareto set contains a plan
``<=`` ``pi``'s). So OPEN holds a cover of every Pareto-optimal plan not yet matched by a
solution, and OPEN is popped in a linear extension of dominance.

Termination, with zero-cost plateaus too: an objective that can be dodged by waiting for
free makes plain MO-CBS's constraint tree infinite (a split need not raise any vector;
infeasible sub-problems are postponed forever). Here the tree is finite: there are
finitely many pairs of member sets and each is split fewer than ``merge_threshold`` times
in the whole tree, so there are finitely many splits; a branch holds at most ``k - 1``
merges, and a node whose agents form one group has no conflicts; every node has finitely
many children (a Pareto set of integer vectors is a finite antichain, Dickson's lemma);
both low levels are finite (finite state spaces once time collapses, and a state holds an
antichain of labels). So the search ends with the whole frontier, or proves
infeasibility, without a horizon. ``merge_threshold = 1`` is a joint search at the first
conflict; larger values split longer (default 16: measured on the paper's 5-robot
instances, where merging 2 agents on a 934-cell map is slow, and on the small plateau
instances of the tests, where splitting long is slow; see ``docs/results.md``). The joint
low level is exponential in the group size, so on large instances the budget may still
stop the search first: deadline or expansions (low-level expansions plus generated
constraint-tree nodes), status ``timeout`` with the solutions found so far in
``frontier`` (each Pareto-optimal) and ``complete = False``. A user-set ``horizon``
(maximum final-arrival time; no time collapse below it) makes the frontier the one of
plans with makespan at most ``horizon``; the result reports ``horizon`` and
``horizon_limited`` (some search pruned at the horizon).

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

import itertools
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass

from planner.cbs.conflicts import earliest, find_conflicts, split_conflict
from planner.cbs.merge import GroupIndex, SplitCount, drop_internal, merged_groups
from planner.cbs.node import ConsList, CTNode, items, push
from planner.cbs.pareto import JointPlan, MoEnv, Vec, pareto_joint, pareto_paths
from planner.cbs.result import plan_result
from planner.cbs.tree import Solve, Verdict, best_first
from planner.constraints import AgentConstraints, Constraint
from planner.costs import Number
from planner.errors import InvalidProblem
from planner.grid import XY
from planner.problem import MapfProblem
from planner.result import PlanResult, Status, StopReason

#: merge two (meta-)agents after this many splits between them in the tree; any value keeps
#: MO-CBS finite (see the module docstring for the measurement behind 16)
DEFAULT_MERGE_THRESHOLD = 16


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


# -- high level ---------------------------------------------------------------------------
GroupPlans = list[JointPlan]
Cons = tuple[tuple[Constraint, ...], ...]  #: per member its constraints, oldest first


class ParetoSearch(Solve):
    """MO-CBS as a strategy of the one constraint-tree loop (:mod:`planner.cbs.tree`).

    Its nodes are :class:`planner.cbs.node.CTNode` with costs packed by :class:`MoEnv`
    (``+`` adds vectors, ``<`` is lexicographic under ``order``), so the OPEN key is the
    node's packed joint vector. A strategy over it overrides ``root_nodes`` (the roots
    from the agents' Pareto sets), ``enough`` (stop early) and ``solved`` (the status):
    :mod:`planner.bbmocbs` does so for BB-MO-CBS-k.
    """

    algorithm = "mocbs"
    node_charge = 1  #: a generated CT node counts as one expansion of the budget

    def __init__(
        self,
        problem: MapfProblem,
        order: Sequence[int] | None,
        time_limit: float | None,
        max_expansions: int | None,
        merge_threshold: int = DEFAULT_MERGE_THRESHOLD,
        horizon: int | None = None,
    ) -> None:
        if not isinstance(merge_threshold, int) or merge_threshold < 1:
            raise InvalidProblem(f"merge_threshold must be at least 1, got {merge_threshold!r}")
        if horizon is not None and (not isinstance(horizon, int) or horizon < 0):
            raise InvalidProblem(f"horizon must be a non-negative integer, got {horizon!r}")
        super().__init__(problem, order, time_limit, max_expansions)
        self.cm = problem.costs
        self.env = MoEnv(self.cm, self.order, horizon)
        self.merge_threshold = merge_threshold
        self.size = problem.grid.size
        self.starts = problem.start_cells
        self.goals = problem.goal_cells
        self.goal_owner = {g: i for i, g in enumerate(self.goals)}
        self.k = problem.num_agents
        self.cache: dict[tuple[tuple[int, ...], Cons], GroupPlans] = {}
        self.group_index = GroupIndex()
        self.splits = SplitCount()  #: splits so far in the whole tree between two groups
        self.sols: list[CTNode] = []

    # -- low level ------------------------------------------------------------------------
    def pareto(self, agent: int, cons: tuple[Constraint, ...]) -> list[tuple[Vec, tuple[int, ...]]]:
        """One agent's Pareto-optimal paths under ``cons`` (cached)."""
        return [(p.vec, p.paths[0]) for p in self.group_pareto((agent,), (cons,))]

    def group_pareto(self, members: tuple[int, ...], cons: Cons) -> GroupPlans:
        """A (meta-)agent's Pareto-optimal plans under its members' constraints (cached)."""
        ck = (members, cons)
        hit = self.cache.get(ck)
        if hit is None:
            self.stats["low_level_searches"] += 1
            compiled = [
                AgentConstraints.compile(c, self.size, self.goals[i])
                for i, c in zip(members, cons, strict=True)
            ]
            if len(members) == 1:
                a = members[0]
                hit = [
                    JointPlan(vec, (cells,), (vec,))
                    for vec, cells in pareto_paths(
                        self.env, self.starts[a], self.goals[a], compiled[0], self.budget
                    )
                ]
            else:
                hit = pareto_joint(
                    self.env,
                    [self.starts[i] for i in members],
                    [self.goals[i] for i in members],
                    compiled,
                    self.budget,
                )
            self.cache[ck] = hit
        return hit

    # -- nodes ----------------------------------------------------------------------------
    def node(
        self,
        cons: tuple[ConsList, ...],
        paths: tuple[tuple[int, ...], ...],
        costs: tuple[int, ...],
        groups: tuple[int, ...],
    ) -> CTNode:
        """A CT node; the agents of a meta-agent never conflict (its plan is joint)."""
        conflicts = find_conflicts(paths, range(self.k), self.goal_owner, self.size)
        return CTNode(cons, groups, paths, costs, costs, groups, {}, conflicts)

    def make(self, picks: Sequence[tuple[Vec, tuple[int, ...]]]) -> CTNode:
        """A root: one path per agent, no constraints, every agent its own group."""
        costs = tuple(self.env.pack(v) for v, _ in picks)
        paths = tuple(c for _, c in picks)
        return self.node((None,) * self.k, paths, costs, tuple(range(self.k)))

    def replace(
        self,
        node: CTNode,
        members: tuple[int, ...],
        cons: tuple[ConsList, ...],
        groups: tuple[int, ...],
    ) -> Iterator[CTNode]:
        """One child per Pareto-optimal plan of ``members`` under ``cons`` (not filtered)."""
        pack = self.env.pack
        base = node.total - sum(node.costs[i] for i in members)
        for plan in self.group_pareto(members, tuple(tuple(items(cons[i])) for i in members)):
            total = base + pack(plan.vec)
            if self.filtered(total):
                continue
            paths = list(node.paths)
            costs = list(node.costs)
            for i, p, v in zip(members, plan.paths, plan.vecs, strict=True):
                paths[i] = p
                costs[i] = pack(v)
            yield self.node(cons, tuple(paths), tuple(costs), groups)

    def filtered(self, total: int) -> bool:
        """Is ``total`` weakly dominated by a solution's (componentwise, packed)?"""
        gd = self.env.guard
        tg = total | gd
        return any((tg - s.total) & gd == gd for s in self.sols)

    # -- the strategy ---------------------------------------------------------------------
    def roots(self) -> Iterable[CTNode]:
        sets = [self.pareto(i, ()) for i in range(self.k)]
        if any(not s for s in sets):
            return ()
        return self.root_nodes(sets)

    def root_nodes(self, sets: list[list[tuple[Vec, tuple[int, ...]]]]) -> Iterator[CTNode]:
        """MO-CBS: one root per combination of the agents' Pareto-optimal paths."""
        for combo in itertools.product(*sets):
            yield self.make(combo)

    def key(self, node: CTNode) -> int:
        return node.total

    def pruned(self, node: CTNode) -> bool:
        return self.filtered(node.total)

    def conflict_free(self, node: CTNode) -> None:
        self.sols.append(node)

    def finished(self) -> bool:
        return self.enough()

    def evaluate(self, node: CTNode, key: int) -> Verdict:
        return Verdict.SPLIT

    def release(self, node: CTNode) -> None:
        pass

    def expand(self, node: CTNode) -> Iterator[CTNode]:
        """Split ``node``'s earliest conflict or, past the merge threshold, merge its groups."""
        sa, sb = split_conflict(earliest(node.conflicts))
        split = (sa[0], sb[0])
        ga, gb = node.groups[split[0].agent], node.groups[split[1].agent]
        assert ga != gb, "a meta-agent's plan is internally conflict-free"
        seen = self.splits.bump(
            self.group_index.members(node.groups, ga), self.group_index.members(node.groups, gb)
        )
        if seen < self.merge_threshold:
            for con in split:
                a = con.agent
                cons = list(node.cons)
                cons[a] = push(cons[a], (con,))
                members = self.group_index.members(node.groups, node.groups[a])
                yield from self.replace(node, members, tuple(cons), node.groups)
            return
        self.stats["merges"] += 1
        new, groups = merged_groups(node.groups, ga, gb)
        members = self.group_index.members(groups, new)
        # the merge rule of the family (planner.cbs.merge): the constraints between the
        # merged agents become internal and are dropped (a plan that satisfies a node's
        # constraints satisfies fewer, so every plan the node covers is still covered, and
        # the smaller horizon makes merges on different branches share one joint search)
        cons = list(node.cons)
        drop_internal(cons, None, members)
        yield from self.replace(node, members, tuple(cons), groups)

    def enough(self) -> bool:
        """Stop early (BB-MO-CBS-k: after k solutions)."""
        return False

    # -- result ---------------------------------------------------------------------------
    def run(self) -> MoPlanResult:
        stop = best_first(self)
        reason = stop.reason  # a budget's, or else whether a solution was found
        if reason in (StopReason.SOLVED, StopReason.EXHAUSTED):
            reason = StopReason.SOLVED if self.sols else StopReason.EXHAUSTED
        return self.result(stop.exhausted, reason)

    def entry(self, node: CTNode) -> FrontierEntry:
        grid, cm, unpack = self.problem.grid, self.cm, self.env.unpack
        return FrontierEntry(
            total=cm.to_units(unpack(node.total)),
            costs=tuple(cm.to_units(unpack(c)) for c in node.costs),
            paths=tuple(tuple(grid.xy(c) for c in p) for p in node.paths),
        )

    def result(self, complete: bool, reason: StopReason) -> MoPlanResult:
        entries = tuple(self.entry(s) for s in self.sols)
        best = min(self.sols, key=lambda s: s.total, default=None)
        if best is not None and self.solved(complete):
            res = plan_result(
                self, self.env, Status.OPTIMAL, reason, self.algorithm, best, best.total
            )
        else:
            status = Status.INFEASIBLE if complete else Status.TIMEOUT
            res = plan_result(self, self.env, status, reason, self.algorithm)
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
    merge_threshold: int = DEFAULT_MERGE_THRESHOLD,
    horizon: int | None = None,
) -> MoPlanResult:
    """The Pareto frontier of joint plans and its lexicographic minimum under ``order``.

    Finite on every instance (see the module docstring); ``merge_threshold`` and the
    optional ``horizon`` (maximum final-arrival time, reported in the result) as there.
    """
    return ParetoSearch(problem, order, time_limit, max_expansions, merge_threshold, horizon).run()
