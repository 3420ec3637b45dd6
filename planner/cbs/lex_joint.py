"""Joint lexicographic A* for a meta-agent: a group of robots planned as one (MA-CBS).

Meta-agent CBS (Sharon, Stern, Sturtevant, Felner, SoCS 2012) merges two agents that keep
conflicting into one meta-agent whose low level searches their joint state. LCBS uses it for
*termination*, not speed: when a leading objective can cost zero, a conflict can be dodged
by waiting for free and the constraint tree below a node can be infinite. Merging a pair
after ``merge_threshold`` conflicts on one branch bounds every branch (at most
``threshold * pairs`` splits between merges, at most ``k - 1`` merges), so the tree is
finite, and the joint low level below is exact and finite, so optimality is kept.

State: ``(positions, parked mask, time)``. A member at its goal may *park* (final arrival)
when its constraints allow it; a parked member stays and costs nothing. Cost of a joint
step: sum of the members' packed action costs. Heuristic: sum of the members' exact static
cost-to-go (consistent). Time collapses past the last constraint, as in LA*.
"""

from __future__ import annotations

import heapq
from collections.abc import Sequence

from planner.budget import Budget
from planner.cbs.joint import heuristic_sum, joint_moves, member_options, park_options
from planner.constraints import AgentConstraints, ConflictTable
from planner.lastar import CHECK_EVERY, LowLevelEnv, SinglePath

JointKey = tuple[int, tuple[int, ...], int]


def plan_joint(
    env: LowLevelEnv,
    starts: Sequence[int],
    goals: Sequence[int],
    cons: Sequence[AgentConstraints],
    table: ConflictTable,
    budget: Budget | None = None,
) -> list[SinglePath] | None:
    """Jointly optimal, internally conflict-free paths for the members; ``None`` if none."""
    k = len(starts)
    grid = env.grid
    nbrs = grid.neighbors
    move, wait = env.packing.move, env.packing.wait
    hs = [env.heuristic(gl) for gl in goals]
    for i in range(k):
        if hs[i][starts[i]] is None:
            return None
    use_table = table.last_time >= 0
    tab = table if use_table else None
    t_stat = max(max(c.last_time for c in cons), table.last_time) + 1
    horizon = env.horizon if env.horizon is not None else -1
    full = (1 << k) - 1

    def later(i: int, t: int) -> int:
        return table.later_visits(goals[i], t)

    start = tuple(starts)
    best: dict[JointKey, tuple[int, int]] = {}
    parent: dict[JointKey, JointKey | None] = {}
    heap: list[tuple[int, int, int, int, tuple[int, ...], int, int, JointKey]] = []
    seq = 0
    later_0 = (lambda i: later(i, 0)) if use_table else None
    for mask, extra in park_options(start, 0, 0, goals, cons, later_0):
        key = (0, start, mask)
        best[key] = (0, extra)
        parent[key] = None
        hv = heuristic_sum(hs, start, mask)
        heap.append((hv, extra, hv, seq, start, mask, 0, key))
        seq += 1
    heapq.heapify(heap)
    expanded = 0
    while heap:
        f, cc, hv, _, pos, mask, t, key = heapq.heappop(heap)
        g = f - hv
        if best[key] != (g, cc):
            continue
        if mask == full:
            if budget is not None:
                budget.charge(expanded)
            return _reconstruct(env, parent, key, goals, cc)
        expanded += 1
        if budget is not None and expanded % CHECK_EVERY == 0:
            budget.charge(CHECK_EVERY)
            expanded = 0
        nt = t + 1
        if nt == horizon + 1:
            env.horizon_hits += 1
            continue
        ct = nt if nt < t_stat else t_stat
        # per member: (cell, packed cost, conflicts with outside agents)
        options = member_options(pos, mask, t, nbrs, move, wait, hs, cons, tab)
        if options is None:
            continue
        later_nt = (lambda i, nt=nt: later(i, nt)) if use_table else None
        for npos, step, ncon in joint_moves(pos, options):
            ng = g + step
            for nmask, extra in park_options(npos, mask, nt, goals, cons, later_nt):
                ncc = cc + ncon + extra
                nkey = (ct, npos, nmask)
                old = best.get(nkey)
                if old is not None and old <= (ng, ncc):
                    continue
                best[nkey] = (ng, ncc)
                parent[nkey] = key
                nh = heuristic_sum(hs, npos, nmask)
                heapq.heappush(heap, (ng + nh, ncc, nh, seq, npos, nmask, nt, nkey))
                seq += 1
    if budget is not None:
        budget.charge(expanded)
    return None


def _reconstruct(
    env: LowLevelEnv,
    parent: dict[JointKey, JointKey | None],
    key: JointKey,
    goals: Sequence[int],
    conflicts: int,
) -> list[SinglePath]:
    chain: list[JointKey] = []
    k_: JointKey | None = key
    while k_ is not None:
        chain.append(k_)
        k_ = parent[k_]
    chain.reverse()
    k = len(goals)
    paths = []
    for i in range(k):
        cells = []
        for _, pos, mask in chain:
            cells.append(pos[i])
            if mask >> i & 1:
                break
        cells_t = tuple(cells)
        paths.append(SinglePath(cells_t, path_cost(env, cells_t), conflicts if i == 0 else 0))
    return paths


def path_cost(env: LowLevelEnv, cells: Sequence[int]) -> int:
    """Packed cost of a path that ends with its final arrival."""
    move, wait = env.packing.move, env.packing.wait
    total = 0
    for a, b in zip(cells, cells[1:], strict=False):
        total += wait[b] if a == b else move[b]
    return total
