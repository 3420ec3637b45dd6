"""Stronger certified lower bounds: LCBS optima of robot pairs over a matching, or of
disjoint groups of conflicting robots.

Paper notation: ``c_i*`` robot i's optimum alone; ``OPT_ij`` the lexicographically least
total of robots i and j planned together, alone on the map (an exact LCBS solve, the same
conflict rules: vertex, swap, stay-at-goal); ``Delta_ij = OPT_ij - c_i* - c_j*``, a cost
vector with ``Delta_ij >=_theta 0``.

The bound. For a set ``M`` of *disjoint* pairs,

    LB_M = sum_i c_i* + sum_{(i, j) in M} Delta_ij.

Why it is certified: every conflict of the validator involves two robots, so any
conflict-free joint plan restricted to robots i and j is a conflict-free plan for the pair,
hence ``c_i + c_j >=_theta OPT_ij``; the pairs of ``M`` are disjoint, the other robots have
``c_a >=_theta c_a*``, and lexicographic order is compatible with addition, so the total of
every plan is ``>=_theta LB_M``. It is the matching form of the weighted pairwise
dependency bound of CBSH (Li, Felner, Boyarski et al. IJCAI 2019); the full weighted
vertex cover is not solved. A horizon only removes plans, so pairs solved without it still
bound the optimum within it.

Which pairs: only pairs whose solo optimal paths conflict can have ``Delta > 0`` (otherwise
those two paths are a joint plan at ``c_i* + c_j*``). They are solved in the order found
(earliest conflict first) while the budget lasts; a pair whose LCBS does not prove its
optimum in its small budget contributes nothing. ``M`` is chosen greedily by ``Delta``,
largest first. A pair proved to have no joint plan proves the whole problem infeasible.

Groups (:func:`group_bound`). The same argument holds for any partition of the robots
into disjoint *groups*: ``LB_P = sum_i c_i* + sum_{G in P} Delta_G`` with ``Delta_G`` the
group's LCBS optimum alone on the map minus its solo optima (or, when LCBS stops on its
budget, its certified CT bound ``min f`` minus them: still a lower bound of the group's
total in every plan, whose restriction to ``G`` is a conflict-free plan of ``G``). A pair's
increase only counts once per robot; a group's counts every interaction inside it (a queue
of eight robots through one gap). Groups are grown greedily in the conflict graph of the
solo paths (:func:`conflict_groups`), at each of the given sizes (levels) while the budget
lasts, and the largest ``LB_P`` (under ``theta``) of any level is kept: a maximum of lower
bounds is one. Measured (random-32-32-10, 400 robots, 1 objective, loaded machine): the matching of
256 pairs gives 8658 over solo optima of 8629, groups of 8/16/32 give 8676/8699/8732 in
0.5/0.3/1.0 s, groups of 64 8767 in 9.6 s (3 of 9 groups stopped on their budget); groups of
32 alone 8740 in 0.8 s of CPU, so 32 is the default level.

>>> from planner.grid import Grid
>>> from planner.costs import CostModel
>>> from planner.lastar import LowLevelEnv
>>> from planner.problem import MapfProblem
>>> from planner.anytime.distance import DistanceTables
>>> from planner.budget import Budget
>>> g = Grid.from_strings(["....", ".@@.", "...."])  # a ring: head-on robots must detour
>>> p = MapfProblem(g, CostModel.unit(g), ((0, 0), (3, 0)), ((3, 0), (0, 0)))
>>> env = LowLevelEnv(g, p.costs.order(), p.costs)
>>> pb = pairwise_bound(p, env, DistanceTables(env), Budget(5.0))
>>> pb.solo, pb.bound, pb.pairs_solved  # one robot takes the 7-step way round
((6,), (10,), 1)
>>> gb = group_bound(p, env, DistanceTables(env), Budget(5.0))
>>> gb.bound, gb.size, gb.groups, gb.solved
((10,), 32, 1, 1)
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

from planner.anytime.distance import DistanceTables
from planner.budget import Budget
from planner.lastar import LowLevelEnv
from planner.lcbs import lcbs
from planner.problem import MapfProblem
from planner.result import Status

#: low-level expansions of each pair's LCBS
PAIR_EXPANSIONS = 20_000


@dataclass(frozen=True)
class PairwiseBound:
    """The bound in quantised units (objective order) and how it was reached."""

    solo: tuple[int, ...]  #: ``sum_i c_i*``
    bound: tuple[int, ...]  #: ``LB_M`` (``>=_theta solo``)
    pairs_found: int  #: pairs whose solo paths conflict
    pairs_solved: int  #: of those, proved optimal by LCBS
    matched: int  #: ``|M|`` with ``Delta > 0``
    infeasible: bool = False  #: a pair has no joint plan: neither has the problem


def conflicting_pairs(paths: Sequence[Sequence[int]]) -> list[tuple[int, int]]:
    """Pairs ``i < j`` whose paths (parking at their ends) conflict, earliest first.

    Linear in the plan's size: cells and moves are hashed per time step.

    >>> conflicting_pairs([(0, 1, 2), (2, 1, 0), (5,)])
    [(0, 1)]
    >>> conflicting_pairs([(0, 1), (1, 0)])  # a swap
    [(0, 1)]
    """
    k = len(paths)
    horizon = max((len(p) for p in paths), default=0)
    seen: set[tuple[int, int]] = set()
    out: list[tuple[int, int]] = []

    def add(i: int, j: int) -> None:
        pair = (min(i, j), max(i, j))
        if pair not in seen:
            seen.add(pair)
            out.append(pair)

    for t in range(horizon):
        here: dict[int, int] = {}
        moves: dict[tuple[int, int], int] = {}
        for i in range(k):
            p = paths[i]
            v = p[t] if t < len(p) else p[-1]
            j = here.get(v)
            if j is not None:
                add(j, i)
            else:
                here[v] = i
            if t + 1 < len(p) and p[t + 1] != v:
                u = p[t + 1]
                back = moves.get((u, v))
                if back is not None:
                    add(back, i)
                moves[(v, u)] = i
    return out


def _solo(
    problem: MapfProblem, env: LowLevelEnv, tables: DistanceTables
) -> tuple[list[tuple[int, ...]], tuple[int, ...], list[tuple[int, int]]]:
    """Each robot's optimum alone ``c_i*`` (quantised, objective order), their sum, and
    the pairs whose solo paths conflict."""
    starts, goals = problem.start_cells, problem.goal_cells
    pk = env.packing
    solo_vec = [
        pk.unpack(tables.packed(int(tables.row(g)[s]))) for s, g in zip(starts, goals, strict=True)
    ]
    solo = tuple(sum(v[o] for v in solo_vec) for o in range(problem.costs.n))
    pairs = conflicting_pairs([tables.descend(s, g) for s, g in zip(starts, goals, strict=True)])
    return solo_vec, solo, pairs


def _allowance(budget: Budget, expansions: int) -> tuple[float | None, int] | None:
    """The seconds left of ``budget`` (``None``: no deadline) and the expansions, at most
    ``expansions``, that one more sub-solve may use; ``None`` when either is spent."""
    left = None if budget.seconds is None else budget.seconds - budget.elapsed()
    cap = expansions
    if budget.max_expansions is not None:
        cap = min(cap, budget.max_expansions - budget.expansions)
    if (left is not None and left <= 0) or cap <= 0:
        return None
    return left, cap


def pairwise_bound(
    problem: MapfProblem,
    env: LowLevelEnv,
    tables: DistanceTables,
    budget: Budget,
    *,
    max_pairs: int | None = None,
    pair_expansions: int = PAIR_EXPANSIONS,
) -> PairwiseBound:
    """``LB_M`` under ``env``'s order (module doc), solving pairs while ``budget`` lasts.

    Each pair's LCBS gets what is left of ``budget`` (at most ``pair_expansions``
    low-level expansions), which is charged with them; this never raises.
    """
    cm = problem.costs
    ranks = env.order.ranks
    n = cm.n
    solo_vec, solo, pairs = _solo(problem, env, tables)
    deltas: list[tuple[tuple[int, ...], int, int, tuple[int, ...]]] = []
    solved = 0
    grid = problem.grid
    for i, j in pairs[:max_pairs]:
        allowance = _allowance(budget, pair_expansions)
        if allowance is None:
            break
        left, cap = allowance
        sub = MapfProblem(
            grid, cm, (problem.starts[i], problem.starts[j]), (problem.goals[i], problem.goals[j])
        )
        r = lcbs(sub, ranks, time_limit=left, max_expansions=cap)
        budget.expansions += r.stats.low_level_expansions
        if r.status is Status.INFEASIBLE:
            return PairwiseBound(solo, solo, len(pairs), solved + 1, 0, infeasible=True)
        if r.status is not Status.OPTIMAL or r.total is None:
            continue
        solved += 1
        opt = cm.quantised(r.total)
        d = tuple(opt[o] - solo_vec[i][o] - solo_vec[j][o] for o in range(n))
        key = tuple(d[o] for o in ranks)
        if key > (0,) * n:
            deltas.append((key, i, j, d))
    deltas.sort(reverse=True)
    used: set[int] = set()
    bound = list(solo)
    matched = 0
    for _, i, j, d in deltas:  # greedy: the largest increase first, each robot once
        if i in used or j in used:
            continue
        used.update((i, j))
        matched += 1
        for o in range(n):
            bound[o] += d[o]
    return PairwiseBound(solo, tuple(bound), len(pairs), solved, matched)


#: the group sizes of :func:`group_bound`'s levels, smallest first
GROUP_SIZES = (32,)
#: low-level expansions of each group's LCBS, per robot of the group
GROUP_EXPANSIONS = 5_000


@dataclass(frozen=True)
class GroupBound:
    """``LB_P`` of the best level in quantised units (objective order), and that level."""

    solo: tuple[int, ...]  #: ``sum_i c_i*``
    bound: tuple[int, ...]  #: ``max_P LB_P`` (``>=_theta solo``)
    size: int = 0  #: the group size of the level that gave ``bound`` (0: none raised it)
    groups: int = 0  #: groups of that level (of two robots or more)
    solved: int = 0  #: of those, proved optimal by LCBS (the rest gave their CT bound)
    levels: int = 0  #: levels tried (the last one may be partial: the budget ran out)
    infeasible: bool = False  #: a group has no joint plan: neither has the problem


def conflict_groups(k: int, pairs: Sequence[tuple[int, int]], size: int) -> list[list[int]]:
    """Disjoint groups of at most ``size`` robots, grown in the conflict graph ``pairs``.

    Greedy: the robot with the most ungrouped conflicting robots starts a group, which
    grows breadth-first through ungrouped conflicting robots (those with the most
    ungrouped conflicts first). Robots with no conflict, or left alone, form no group.

    >>> conflict_groups(5, [(0, 1), (1, 2), (3, 4)], 2)
    [[1, 0], [3, 4]]
    >>> conflict_groups(5, [(0, 1), (1, 2), (3, 4)], 8)
    [[1, 0, 2], [3, 4]]
    """
    nb: list[set[int]] = [set() for _ in range(k)]
    for i, j in pairs:
        nb[i].add(j)
        nb[j].add(i)
    free = {a for a in range(k) if nb[a]}
    groups: list[list[int]] = []
    while free:
        a = max(free, key=lambda x: (len(nb[x] & free), -x))
        group, frontier = [a], deque([a])
        free.discard(a)
        while frontier and len(group) < size:
            b = frontier.popleft()
            for c in sorted(nb[b] & free, key=lambda x: (-len(nb[x] & free), x)):
                if len(group) >= size:
                    break
                group.append(c)
                free.discard(c)
                frontier.append(c)
        if len(group) > 1:
            groups.append(group)
    return groups


def group_bound(
    problem: MapfProblem,
    env: LowLevelEnv,
    tables: DistanceTables,
    budget: Budget,
    *,
    sizes: Sequence[int] = GROUP_SIZES,
    group_expansions: int = GROUP_EXPANSIONS,
) -> GroupBound:
    """``max_P LB_P`` over partitions into conflict groups of each of ``sizes`` (module doc).

    Each group's LCBS gets what is left of ``budget`` (at most ``group_expansions`` low-level
    expansions per robot of the group), which is charged with them; a level cut short by
    the budget still bounds (its unsolved groups add nothing). This never raises.
    """
    cm = problem.costs
    ranks = env.order.ranks
    n, k = cm.n, problem.num_agents
    solo_vec, solo, pairs = _solo(problem, env, tables)
    best = GroupBound(solo, solo)
    zero = (0,) * n
    levels = 0
    for size in sizes:
        groups = conflict_groups(k, pairs, size)
        if not groups:
            break
        levels += 1
        lift = [0] * n
        solved = 0
        for group in groups:
            allowance = _allowance(budget, group_expansions * len(group))
            if allowance is None:
                break
            left, cap = allowance
            sub = MapfProblem(
                problem.grid,
                cm,
                tuple(problem.starts[a] for a in group),
                tuple(problem.goals[a] for a in group),
            )
            r = lcbs(sub, ranks, time_limit=left, max_expansions=cap)
            budget.expansions += r.stats.low_level_expansions
            if r.status is Status.INFEASIBLE:
                return GroupBound(solo, solo, size, len(groups), solved, levels, infeasible=True)
            if r.status is Status.OPTIMAL and r.total is not None:
                solved += 1
                got = cm.quantised(r.total)
            elif r.lower_bound is not None:  # LCBS's certified CT bound at its stop
                got = cm.quantised(r.lower_bound)
            else:
                continue
            d = tuple(got[o] - sum(solo_vec[a][o] for a in group) for o in range(n))
            if tuple(d[o] for o in ranks) > zero:  # (never below: LCBS's root is the solo sum)
                lift = [x + y for x, y in zip(lift, d, strict=True)]
        bound = tuple(x + y for x, y in zip(solo, lift, strict=True))
        if tuple(bound[o] for o in ranks) > tuple(best.bound[o] for o in ranks):
            best = GroupBound(solo, bound, size, len(groups), solved, levels)
        if len(groups) == 1 and len(groups[0]) == len({a for p in pairs for a in p}):
            break  # one group holds every conflicting robot: larger ones are the same
    return GroupBound(solo, best.bound, best.size, best.groups, best.solved, levels)
