"""MO-CBS's multi-objective low levels: Pareto A* for one robot and for a meta-agent.

Moved out of :mod:`planner.mocbs` (whose tree search uses them); the guarantees are stated
on each function. Costs are packed as in MO-CBS (one guarded integer per vector, so a
componentwise comparison is one subtraction and a mask, see :class:`MoEnv`).
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field

from planner.budget import Budget
from planner.cbs.joint import heuristic_sum, joint_moves, member_options, park_options
from planner.constraints import AgentConstraints
from planner.costs import HEADROOM_BITS, CostModel, LexOrder
from planner.lastar import CHECK_EVERY, backward_dijkstra

Vec = tuple[int, ...]


@dataclass(eq=False)
class MoEnv:
    """Per-problem data of the multi-objective low levels: costs, cached heuristics, horizon.

    ``horizon`` (``None``: none) caps every path's final-arrival time; ``horizon_hits``
    counts the searches in which it pruned something.

    Inside the low levels a cost vector is one integer (:meth:`pack`): component ``i`` sits
    in a field of ``bits + 1`` bits, the fields in the order's rank order (highest priority
    on top), each with a zero guard bit on top. Sums never reach a guard bit (``bits``
    exceeds every sum a search forms, as in :class:`planner.costs.Packing`), so integer
    ``+`` adds vectors, integer ``<`` is the lexicographic order under ``order``, and
    ``a <= b`` componentwise iff ``((b | guard) - a) & guard == guard`` (each field keeps
    its guard bit exactly when it does not borrow; a field never borrows from the next).
    """

    costs: CostModel
    order: LexOrder
    horizon: int | None = None
    horizon_hits: int = 0
    guard: int = field(init=False, repr=False)
    move: list[int] = field(init=False, repr=False)  #: packed cost of entering each cell
    wait: list[int] = field(init=False, repr=False)  #: packed cost of waiting at each cell

    def __post_init__(self) -> None:
        self._h: dict[int, list[int | None]] = {}
        cm = self.costs
        n = cm.n
        vmax = max(1, max(max(t) for t in cm.move), max(max(t) for t in cm.wait))
        self._bits = int(vmax).bit_length() + HEADROOM_BITS
        width = self._bits + 1
        self._shift = [0] * n
        for r, obj in enumerate(self.order.ranks):
            self._shift[obj] = width * (n - 1 - r)
        self.guard = sum(1 << (width * j + self._bits) for j in range(n))
        size = cm.grid.size
        self.move = [self.pack([cm.move[i][c] for i in range(n)]) for c in range(size)]
        self.wait = [self.pack([cm.wait[i][c] for i in range(n)]) for c in range(size)]

    def pack(self, vec: Sequence[int]) -> int:
        """A quantised vector (objective order) as one integer (see the class docstring)."""
        return sum(int(x) << sh for x, sh in zip(vec, self._shift, strict=True))

    def unpack(self, packed: int) -> Vec:
        """Inverse of :meth:`pack`."""
        mask = (1 << self._bits) - 1
        return tuple((packed >> sh) & mask for sh in self._shift)

    def heuristic(self, goal: int) -> list[int | None]:
        """Packed exact static cost-to-go to ``goal``, per objective (``None``: unreachable)."""
        h = self._h.get(goal)
        if h is None:
            cm = self.costs
            per = [backward_dijkstra(cm.grid.neighbors, cm.move[i], goal) for i in range(cm.n)]
            h = [
                None if per[0][c] is None else self.pack([p[c] for p in per])  # type: ignore[misc]
                for c in range(cm.grid.size)
            ]
            self._h[goal] = h
        return h

    def collapse_time(self, cons: Sequence[AgentConstraints]) -> int:
        """The time ``T`` from which states are merged (no collapse below the horizon)."""
        t_stat = max((c.last_time for c in cons), default=-1) + 1
        if self.horizon is not None:
            t_stat = max(t_stat, self.horizon + 1)
        return t_stat


class _Label:
    __slots__ = ("g", "cell", "t", "parent", "alive")

    def __init__(self, g: int, cell: int, t: int, parent: _Label | None) -> None:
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
    size = env.costs.grid.size
    h = env.heuristic(goal)
    if h[start] is None:
        return []
    if start in cons.ranges and cons.ranges[start] <= 0:
        return []
    move, wait, gd = env.move, env.wait, env.guard
    nbrs = env.costs.grid.neighbors
    t_stat = env.collapse_time((cons,))
    horizon = env.horizon if env.horizon is not None else -1
    pruned = False
    goal_ok = goal not in cons.ranges
    labels: dict[int, list[_Label]] = {}
    sols: list[_Label] = []
    seq = itertools.count()
    root = _Label(0, start, 0, None)
    labels[start] = [root]
    h0 = h[start]
    assert h0 is not None
    # (packed f: lexicographic under the order, time, seq, terminal?, label)
    heap: list[tuple[int, int, int, bool, _Label]] = [(h0, 0, next(seq), False, root)]
    expanded = 0
    while heap:
        _, _, _, terminal, lab = heapq.heappop(heap)
        if not lab.alive:
            continue
        g = lab.g
        gg = g | gd
        if any((gg - s.g) & gd == gd for s in sols):
            continue
        if terminal:
            sols.append(lab)
            continue
        expanded += 1
        if budget is not None and expanded % CHECK_EVERY == 0:
            budget.charge(CHECK_EVERY)
            expanded = 0
        v, t = lab.cell, lab.t
        if v == goal and goal_ok and cons.may_finish(goal, t):
            heapq.heappush(heap, (g, t, next(seq), True, lab))
        nt = t + 1
        if nt == horizon + 1:
            pruned = True
            continue
        kt = (nt if nt < t_stat else t_stat) * size
        for u in (*nbrs[v], v):
            hu = h[u]
            if hu is None or cons.blocked(v, u, t):
                continue
            ng = g + (wait[v] if u == v else move[u])
            nf = ng + hu
            ff = nf | gd
            if any((ff - s.g) & gd == gd for s in sols):
                continue
            key = kt + u
            keep = _admit(labels.get(key), ng, gd)
            if keep is None:
                continue
            nl = _Label(ng, u, nt, lab)
            keep.append(nl)
            labels[key] = keep
            heapq.heappush(heap, (nf, nt, next(seq), False, nl))
    if budget is not None:
        budget.charge(expanded)
    if pruned:
        env.horizon_hits += 1
    out = []
    for lab in sols:
        cells = []
        cur: _Label | None = lab
        while cur is not None:
            cells.append(cur.cell)
            cur = cur.parent
        cells.reverse()
        out.append((env.unpack(lab.g), tuple(cells)))
    return out


def _admit(here: list | None, g: int, gd: int) -> list | None:
    """``here`` without the labels ``g`` dominates, or ``None`` if one weakly dominates ``g``.

    The caller appends the new label and stores the list back (``gd``: the guard bits).
    """
    if here is None:
        return []
    gg = g | gd
    for o in here:
        if (gg - o.g) & gd == gd:
            return None
    keep = []
    for o in here:
        if ((o.g | gd) - g) & gd == gd:
            o.alive = False
        else:
            keep.append(o)
    return keep


@dataclass(frozen=True)
class JointPlan:
    """One Pareto-optimal plan of a group: summed vector, member paths and member vectors."""

    vec: Vec
    paths: tuple[tuple[int, ...], ...]
    vecs: tuple[Vec, ...]


class _JLabel:
    __slots__ = ("g", "pos", "mask", "t", "parent", "alive")

    def __init__(
        self, g: int, pos: tuple[int, ...], mask: int, t: int, parent: _JLabel | None
    ) -> None:
        self.g = g
        self.pos = pos
        self.mask = mask
        self.t = t
        self.parent = parent
        self.alive = True


def pareto_joint(
    env: MoEnv,
    starts: Sequence[int],
    goals: Sequence[int],
    cons: Sequence[AgentConstraints],
    budget: Budget | None = None,
) -> list[JointPlan]:
    """All Pareto-optimal internally conflict-free plans of a group (a meta-agent).

    State ``(positions, parked mask, time)``: a member at its goal may *park* (final
    arrival) when its constraints allow it; a parked member stays and costs nothing, and
    no other member may enter its cell. A joint step is one action per unparked member
    without vertex or swap conflicts between members; its vector is the sum of theirs.
    Heuristic: the sum of the members' exact static cost-to-go (admissible and consistent
    componentwise). Time collapses past the members' last constraint as in
    :func:`pareto_paths`, so the state space is finite. One plan per Pareto-optimal summed
    vector, in increasing lexicographic order under ``env.order``; empty when the group has
    no plan. Raises :class:`planner.budget.BudgetExceeded` when ``budget`` runs out.
    """
    k = len(starts)
    nbrs = env.costs.grid.neighbors
    move, wait, gd = env.move, env.wait, env.guard
    hs = [env.heuristic(gl) for gl in goals]
    for i in range(k):
        if hs[i][starts[i]] is None:
            return []
        r = cons[i].ranges.get(starts[i])
        if r is not None and r <= 0:
            return []
    t_stat = env.collapse_time(cons)
    horizon = env.horizon if env.horizon is not None else -1
    pruned = False
    full = (1 << k) - 1

    labels: dict[tuple[int, tuple[int, ...], int], list[_JLabel]] = {}
    sols: list[_JLabel] = []
    seq = itertools.count()
    heap: list[tuple[int, int, int, _JLabel]] = []
    start = tuple(starts)
    for mask, _ in park_options(start, 0, 0, goals, cons):
        lab = _JLabel(0, start, mask, 0, None)
        labels[(0, start, mask)] = [lab]
        heapq.heappush(heap, (heuristic_sum(hs, start, mask), 0, next(seq), lab))
    expanded = 0
    while heap:
        _, _, _, lab = heapq.heappop(heap)
        if not lab.alive:
            continue
        g = lab.g
        gg = g | gd
        if any((gg - s.g) & gd == gd for s in sols):
            continue
        if lab.mask == full:
            sols.append(lab)
            continue
        expanded += 1
        if budget is not None and expanded % CHECK_EVERY == 0:
            budget.charge(CHECK_EVERY)
            expanded = 0
        pos, mask, t = lab.pos, lab.mask, lab.t
        nt = t + 1
        if nt == horizon + 1:
            pruned = True
            continue
        ct = nt if nt < t_stat else t_stat
        options = member_options(pos, mask, t, nbrs, move, wait, hs, cons)
        if options is None:
            continue
        for npos, step, _ in joint_moves(pos, options):
            ng = g + step
            for nmask, _ in park_options(npos, mask, nt, goals, cons):
                nf = ng + heuristic_sum(hs, npos, nmask)
                ff = nf | gd
                if any((ff - s.g) & gd == gd for s in sols):
                    continue
                key = (ct, npos, nmask)
                keep = _admit(labels.get(key), ng, gd)
                if keep is None:
                    continue
                nl = _JLabel(ng, npos, nmask, nt, lab)
                keep.append(nl)
                labels[key] = keep
                heapq.heappush(heap, (nf, nt, next(seq), nl))
    if budget is not None:
        budget.charge(expanded)
    if pruned:
        env.horizon_hits += 1
    return [_joint_plan(env, s, k) for s in sols]


def _joint_plan(env: MoEnv, lab: _JLabel, k: int) -> JointPlan:
    chain: list[_JLabel] = []
    cur: _JLabel | None = lab
    while cur is not None:
        chain.append(cur)
        cur = cur.parent
    chain.reverse()
    paths, vecs = [], []
    for i in range(k):
        cells = []
        for c in chain:
            cells.append(c.pos[i])
            if c.mask >> i & 1:
                break
        paths.append(tuple(cells))
        vecs.append(path_vec(env, cells))
    return JointPlan(env.unpack(lab.g), tuple(paths), tuple(vecs))


def path_vec(env: MoEnv, cells: Sequence[int]) -> Vec:
    """Cost vector (objective order) of a path that ends with its final arrival."""
    total = 0
    for a, b in zip(cells, cells[1:], strict=False):
        total += env.wait[b] if a == b else env.move[b]
    return env.unpack(total)
