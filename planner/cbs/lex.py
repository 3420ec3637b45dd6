"""LCBS as a strategy of the one constraint-tree loop (:func:`planner.cbs.tree.best_first`).

The paper's Alg. 4 and its guarantee are stated in :mod:`planner.lcbs`; this module is the
strategy: the root, the OPEN key ``f = N.cost + h`` (packed, lexicographic under the
order), lazy evaluation (:mod:`planner.cbs.lex_eval`), the split (or the disjoint split of
:mod:`planner.cbs.disjoint`), bypass and merge of :meth:`LexSearch.expand`, settling a
relaxed solution, and the result.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from dataclasses import replace
from operator import attrgetter

from planner.cbs.conflicts import Conflict, Side, split_conflict
from planner.cbs.corridor import CorridorIndex
from planner.cbs.cost_corridor import CostCorridors
from planner.cbs.disjoint import Branch, disjoint_children, splittable
from planner.cbs.lex_eval import ClassifyKey, Eval, evaluate, pair_key
from planner.cbs.lex_joint import path_cost
from planner.cbs.lex_low import LexLowLevel, Replan
from planner.cbs.lexconfig import ConflictRank, LcbsConfig, positive_lead, relaxes
from planner.cbs.mdd import MddCache
from planner.cbs.merge import SplitCount, drop_internal, merged_groups, merged_pairs
from planner.cbs.node import ConsList, CTNode, push, relabel
from planner.cbs.pairs import PairPlans
from planner.cbs.result import plan_result
from planner.cbs.team import TeamCheck, run_team
from planner.cbs.tiers import pairwise_budget
from planner.cbs.tree import Solve, Stop, Unsolvable, Verdict, best_first
from planner.constraints import EMPTY_TABLE, AgentConstraints, ConflictTable, Kind, Occupancy
from planner.errors import InvalidProblem
from planner.lastar import LowLevelEnv
from planner.problem import MapfProblem
from planner.result import PlanResult, Status, StopReason

_RANK = attrgetter("rank")  #: lex_eval.priority as a key (its value is kept on each Eval)
#: a threshold that is never reached
NEVER = 1 << 62
#: the team check plans everyone jointly only where ``(5 * free cells) ** robots`` (joint
#: placements times joint moves, a bound on the joint A*'s work) is at most this
TEAM_WORK = 1 << 18


def inherit(kid: CTNode, parent: CTNode) -> CTNode:
    """``kid`` with ``parent``'s floor and done cost corridors (a subset of its plans)."""
    kid.floor = max(kid.floor, parent.floor)
    kid.done = parent.done
    return kid


class LexSearch(Solve):
    """One LCBS solve: the strategy, its low level (``low``) and its counters."""

    node_charge = 0

    def __init__(
        self,
        problem: MapfProblem,
        order: Sequence[int] | None,
        time_limit: float | None,
        max_expansions: int | None,
        config: LcbsConfig,
        env: LowLevelEnv | None = None,
        init_cons: tuple[ConsList, ...] | None = None,
        positive: bool | None = None,
    ) -> None:
        super().__init__(problem, order, time_limit, max_expansions)
        self.config = config
        if env is None:
            env = LowLevelEnv(problem.grid, self.order, problem.costs, config.horizon)
        self.env = env
        self.init_cons = init_cons
        for name in (
            "merge_threshold",
            "tree_merge_threshold",
            "pair_check_threshold",
            "team_check_threshold",
        ):
            value = getattr(config, name)
            if value is not None and value < 1:
                raise InvalidProblem(f"{name} must be at least 1, got {value}")
        if positive is None:  # a sub-search is given its parent's (same grid and costs)
            positive = positive_lead(problem, self.order.ranks[0])
        self.positive = positive
        #: per-branch threshold: only where termination needs it (zero-cost plateaus)
        self.merge_threshold = NEVER if positive else config.merge_threshold
        #: disjoint splits here (see ``LcbsConfig.disjoint_plateaus``)
        self.disjoint = config.disjoint and (positive or config.disjoint_plateaus)
        tree = config.tree_merge_threshold
        self.tree_merge_threshold = NEVER if tree is None or not positive else tree
        check = config.pair_check_threshold
        self.pair_check_threshold = NEVER if check is None or not positive else check
        team = None if init_cons is not None else config.team_check_threshold
        free = int(problem.grid.passable.sum())
        #: the whole team's joint A* is small (three robots on at most 12 free cells)
        small = (5 * free) ** problem.num_agents <= TEAM_WORK
        self.team = TeamCheck(problem.num_agents, small, team, config.team_budgeted)
        self.tree_pairs = SplitCount()  #: splits per pair of member sets over the whole tree
        self.pair_cache: dict[tuple[int, int], int | None] = {}
        self.pair_spent = 0  #: low-level expansions used by pairwise sub-searches
        self.pair_cut = 0  #: of which by sub-searches stopped on their budget
        self.pair_plans = PairPlans()  #: solved pairs, reused across nodes (planner.cbs.pairs)
        self.k = problem.num_agents
        self.width = problem.grid.width
        self.relax = relaxes(config.conflict_rank, env, problem)
        self.corridors = CorridorIndex(problem.grid)
        self.cost_corridors = CostCorridors(self.corridors, env)
        #: kept apart from ``stats``: SearchStats mirrors the response schema's fields
        self.corridor_splits = 0
        self.cost_corridor_splits = 0
        self.disjoint_splits = 0  #: expansions split by planner.cbs.disjoint
        self.mutex_splits = 0  #: splits by mutex-derived constraints (planner.cbs.mutex)
        self.mdds = MddCache()  #: cost and time MDDs of the agents (planner.cbs.mdd)
        self.classified: dict[ClassifyKey, tuple[Eval | None, list[object]]] = {}
        self.low = LexLowLevel(problem, env, self.budget, self.relax, self.stats)
        self.solution: CTNode | None = None

    # -- entry points ---------------------------------------------------------------------
    def run(self) -> PlanResult:
        status, reason, node, bound = self.search()
        return self.result(status, reason, node, bound)

    def search(self) -> tuple[Status, StopReason, CTNode | None, int | None]:
        """Best-first search of the CT: (status, reason, solution node, packed bound)."""
        stop: Stop[int] = best_first(self)
        node = self.solution
        if node is not None:
            return Status.OPTIMAL, StopReason.SOLVED, node, node.total
        if stop.exhausted:
            return Status.INFEASIBLE, StopReason.EXHAUSTED, None, None
        return Status.TIMEOUT, stop.reason, None, stop.bound

    # -- the strategy ---------------------------------------------------------------------
    def roots(self) -> list[CTNode]:
        low = self.low
        paths: list[tuple[int, ...]] = []
        lbs: list[int] = []
        occ = Occupancy.build((), low.size)
        cons: tuple[ConsList, ...] = self.init_cons or (None,) * self.k
        for i in range(self.k):
            table = ConflictTable.from_occupancy(occ.copy(), paths)
            static = self.env.distance(low.starts[i], low.goals[i])
            plan = low.plan_group((i,), cons, table, 0 if static is None else static)
            if plan is None:
                return []
            paths.append(plan.paths[0])
            lbs.append(plan.lb)
            occ.add(plan.paths[0])
        groups = tuple(range(self.k))
        conflicts = low.conflicts(tuple(paths), groups)
        return [low.make(cons, groups, tuple(paths), tuple(lbs), groups, {}, conflicts)]

    def key(self, node: CTNode) -> int:
        f = node.lb_total + node.h
        return f if f >= node.floor else node.floor

    def pruned(self, node: CTNode) -> bool:
        return False

    def conflict_free(self, node: CTNode) -> CTNode | None:
        if node.lb_total != node.total:
            node = self.settle(node)  # same constraints, exact paths
            if node.conflicts:
                return node
        self.solution = node
        return None

    def finished(self) -> bool:
        return self.solution is not None

    def evaluate(self, node: CTNode, key: int) -> Verdict:
        if node.evals is not None:
            return Verdict.SPLIT
        if not evaluate(self, node):
            return Verdict.DROP  # some conflict cannot be resolved: empty subtree
        return Verdict.REPUSH if self.key(node) > key else Verdict.SPLIT

    def release(self, node: CTNode) -> None:
        self.low.store(node)

    def split(self, c: Conflict) -> tuple[Side, Side]:
        return split_conflict(c, self.config.target_reasoning)

    def expand(self, node: CTNode) -> list[CTNode]:
        """Children of ``node``; bypassing or merging may instead return one new node."""
        low = self.low
        assert node.evals is not None
        # most cardinal first; among cardinal ones the costliest to resolve (it raises the
        # bound most), then the earliest (evals are in time order and max keeps the first)
        best = max(node.evals, key=_RANK)  # priority(), read from each evaluation
        c = best.conflict
        ga, gb = node.groups[c.a], node.groups[c.b]
        pk = (min(ga, gb), max(ga, gb))
        # counted over the whole tree: at most that many splits per pair of member sets in
        # all, so even an unsolvable instance is proved in a finite tree
        ma = low.group_index.members(node.groups, ga)
        mb = low.group_index.members(node.groups, gb)
        seen = self.tree_pairs.bump(ma, mb)
        if self.team.due(self.stats["ct_expanded"], self.budget.expansions):
            # the tree keeps growing on a problem small enough to plan as one: the joint
            # A* of everyone settles it (optimum or proof of none) where CBS would not
            finished, team = run_team(self, self.team)  # planner.cbs.team
            if finished:
                if team is None:
                    raise Unsolvable
                self.solution = team  # the optimum of the whole problem: the loop stops
                return []
        if seen == self.pair_check_threshold and not self.jointly_solvable(ma + mb):
            raise Unsolvable
        if seen >= self.tree_merge_threshold or node.pairs.get(pk, 0) + 1 >= self.merge_threshold:
            merged = self.merge(node, ga, gb)
            return [] if merged is None else [inherit(merged, node)]
        if best.cardinality == 2:
            self.stats["cardinal_conflicts"] += 1
        elif best.cardinality == 1:
            self.stats["semi_cardinal_conflicts"] += 1
        if c.kind is Kind.RANGE:
            self.stats["target_conflicts"] += 1
        if best.rectangle:
            self.stats["rectangle_splits"] += 1
        if best.corridor:
            self.corridor_splits += 1
        if best.cost_corridor is not None:
            self.cost_corridor_splits += 1
        if best.mutex:
            self.mutex_splits += 1
        kids: list[CTNode] = []
        pairs = dict(node.pairs)
        pairs[pk] = pairs.get(pk, 0) + 1
        if self.disjoint and splittable(best) and best.cost_corridor is None:
            self.disjoint_splits += 1
            branches: Iterable[Branch] = disjoint_children(self, node, best, pairs)
        else:  # lazily: a bypass on the first side needs no second child
            branches = (
                (self.apply(node, con, plan, pairs), delta, bound, plan.members)
                for con, plan, delta, bound in zip(
                    best.cons, best.plans, best.deltas, best.bounds, strict=True
                )
                if plan is not None and delta is not None and bound is not None
            )
        for kid, delta, bound, members in branches:
            if (
                self.config.bypass
                and delta == 0
                and bound == 0
                and len(kid.conflicts) < len(node.conflicts)
            ):
                # same cost and bound, fewer conflicts: adopt the path, keep the parent's
                # constraints (and so the parent's bounds)
                self.stats["bypasses"] += 1
                adopted = low.make(
                    node.cons,
                    node.cids,
                    kid.paths,
                    node.lbs,
                    node.groups,
                    node.pairs,
                    kid.conflicts,
                    kid.costs,
                )
                return [inherit(low.derived(adopted, node, members), node)]
            kids.append(inherit(kid, node))
        cc = best.cost_corridor
        if cc is not None and cc.rest is not None:
            # R: the plans of neither side, each with an off-side entry (cost_corridor)
            rest = low.make(
                node.cons,
                node.cids,
                node.paths,
                node.lbs,
                node.groups,
                pairs,
                node.conflicts,
                node.costs,
            )
            rest = inherit(low.derived(rest, node, ()), node)
            rest.floor = max(node.floor, node.lb_total + max(best.floor, cc.rest))
            rest.done = node.done | {cc.mark}
            kids.append(rest)
        return kids

    def apply(
        self, node: CTNode, side: Side, plan: Replan, pairs: dict[tuple[int, int], int]
    ) -> CTNode:
        low = self.low
        agent = side[0].agent
        cons = list(node.cons)
        cons[agent] = push(cons[agent], side)
        cids = list(node.cids)
        cids[agent] = low.child_cid(node.cids[agent], side)
        new, costs, lbs = low.replaced(node, plan)
        conflicts = low.child_conflicts(node, new, node.groups, plan.members)
        kid = low.make(tuple(cons), tuple(cids), new, lbs, node.groups, pairs, conflicts, costs)
        return low.derived(kid, node, plan.members)

    def jointly_solvable(self, agents: tuple[int, ...]) -> bool:
        """Have ``agents`` alone, without constraints, a joint plan? (If not, none has.)"""
        low = self.low
        free = [AgentConstraints.compile((), low.size, low.goals[i]) for i in agents]
        return low.plan_joint(agents, free, EMPTY_TABLE) is not None

    def settle(self, node: CTNode) -> CTNode:
        """A conflict-free node whose relaxed paths cost more than their exact bounds.

        Replaces those paths with exact ones (same constraints, conflicts with the others
        avoided where the cost allows), so the node's cost is its bound; the conflicts this
        brings back are split as usual.
        """
        low = self.low
        self.stats["settled_nodes"] += 1
        paths = list(node.paths)
        occ = low.occ(node).copy()
        for i in range(self.k):
            if node.lbs[i] < node.costs[i]:
                occ.remove(paths[i])
                others = [paths[j] for j in range(self.k) if j != i]
                table = ConflictTable.from_occupancy(occ.copy(), others)
                sp = low.plan_single(i, node.cons[i], table, False)
                assert sp is not None and sp.cost == node.lbs[i]
                paths[i] = sp.cells
                occ.add(sp.cells)
        new = tuple(paths)
        lbs = tuple(path_cost(self.env, p) for p in new)  # all exact now
        conflicts = low.conflicts(new, node.groups)
        return low.make(node.cons, node.cids, new, lbs, node.groups, node.pairs, conflicts, lbs)

    def merge(self, node: CTNode, ga: int, gb: int) -> CTNode | None:
        """Merge groups ``ga`` and ``gb`` into one meta-agent and replan it jointly."""
        self.stats["merges"] += 1
        new, groups = merged_groups(node.groups, ga, gb)
        merged = self.replan_merged(node, groups, new, merged_pairs(node.pairs, ga, gb, new))
        if merged is not None and self.config.merge_floor:
            merged.floor = max(merged.floor, self.key(node))  # sound: planner.cbs.merge
        return merged

    def replan_merged(
        self, node: CTNode, groups: tuple[int, ...], new: int, pairs: dict[tuple[int, int], int]
    ) -> CTNode | None:
        """``node`` regrouped as ``groups`` with the group ``new`` replanned jointly."""
        low = self.low
        members = low.group_index.members(groups, new)
        cons, cids = list(node.cons), list(node.cids)
        drop_internal(cons, cids, members, low.cid)
        plan = low.plan_group(members, tuple(cons), low.table(node, members))
        if plan is None:  # no joint plan under these constraints: the subtree is empty
            return None
        paths, costs, lbs = low.replaced(node, plan)
        conflicts = low.child_conflicts(node, paths, groups, members)
        merged = low.make(tuple(cons), tuple(cids), paths, lbs, groups, pairs, conflicts, costs)
        return low.derived(merged, node, members)

    def pair_increase(self, node: CTNode, a: int, b: int) -> int | None:
        """Lower bound on the joint cost increase of singletons ``a`` and ``b`` alone.

        A two-agent LCBS under both agents' constraints, ignoring everyone else: its optimum
        (or its lower bound when its small budget runs out) minus the two current costs.
        ``None`` when the pair has no joint plan at all.
        """
        if a > b:
            a, b = b, a
        key = pair_key(node, a, b)
        if key not in self.pair_cache and self.config.pairwise_reuse:
            hit = self.pair_plans.lookup((a, b), node.cons[a], node.cons[b])
            if hit is not None:
                self.pair_cache[key] = hit[0]
        if key not in self.pair_cache:
            cfg = self.config
            per = pairwise_budget(
                cfg, len(self.order.ranks), self.pair_spent, self.budget, self.pair_cut
            )
            if per == 0:
                return 0  # over its share: no bound from this pair (0 is always a bound)
            p = self.problem
            sub_problem = MapfProblem(
                p.grid, p.costs, (p.starts[a], p.starts[b]), (p.goals[a], p.goals[b])
            )
            remaining = None
            if self.budget.seconds is not None:
                remaining = max(self.budget.deadline - time.monotonic(), 0.0)
            sub = LexSearch(
                sub_problem,
                self.order.ranks,
                remaining,
                per,
                # no merging inside: the expansion budget already bounds the sub-search
                replace(
                    cfg,
                    pairwise=False,
                    merge_threshold=1 << 30,
                    tree_merge_threshold=None,
                    pair_check_threshold=None,
                    conflict_rank=ConflictRank.RELAXED if self.relax else ConflictRank.EXACT,
                ),
                env=self.env,
                init_cons=(relabel(node.cons[a], 0), relabel(node.cons[b], 1)),
                positive=self.positive,
            )
            status, _, solved, bound = sub.search()
            self.stats["low_level_searches"] += sub.stats["low_level_searches"]
            self.budget.charge(sub.budget.expansions)
            self.pair_spent += sub.budget.expansions
            if status is Status.INFEASIBLE:
                self.pair_cache[key] = None
                self.pair_plans.store((a, b), node.cons[a], node.cons[b], (None, None))
            elif solved is not None:  # exact: its plan may answer descendants' keys
                self.pair_cache[key] = solved.total
                plan = (solved.paths[0], solved.paths[1])
                self.pair_plans.store((a, b), node.cons[a], node.cons[b], (solved.total, plan))
            else:  # a sub-search stopped before any bound falls back to no increase
                self.pair_cut += sub.budget.expansions
                self.pair_cache[key] = node.lbs[a] + node.lbs[b] if bound is None else bound
        value = self.pair_cache[key]
        if value is None:
            return None
        return value - node.lbs[a] - node.lbs[b]

    # -- result ---------------------------------------------------------------------------
    @property
    def algorithm(self) -> str:
        """The name the result carries (a variant of the strategy says its own)."""
        return "lcbs"

    def result(
        self,
        status: Status,
        reason: StopReason,
        node: CTNode | None = None,
        bound: int | None = None,
    ) -> PlanResult:
        return plan_result(self, self.env, status, reason, self.algorithm, node, bound)
