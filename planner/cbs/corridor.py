"""Corridor reasoning: one split for two robots crossing a corridor in opposite directions.

A *corridor* is a maximal chain ``c_1 .. c_k`` (``k >= 1``) of free cells with exactly two
free neighbours each; ``x_1`` is ``c_1``'s neighbour outside the chain and ``x_2`` is
``c_k``'s. Robot ``a`` crosses toward ``c_k`` and robot ``b`` toward ``c_1``; neither
starts inside the chain. A plain CBS split there delays one robot by one step per node,
so the tree grows with the corridor's length (Li et al., "New Techniques for Pairwise
Symmetry Breaking in Multi-Agent Path Finding", ICAPS 2020). Instead split once:

* ``A``: ``a`` is not at ``c_k`` at any time in ``[0, min(t'_a - 1, t_b + k - 1)]``;
* ``B``: ``b`` is not at ``c_1`` at any time in ``[0, min(t'_b - 1, t_a + k - 1)]``;

with ``t_a`` a lower bound of ``a``'s arrival at ``c_k`` (its static step distance) and
``t'_a`` a lower bound of ``a``'s arrival at ``c_k`` from ``x_2``'s side (the step
distance with the edge into ``c_k`` from inside the chain removed); ``t_b``, ``t'_b``
likewise for ``b`` at ``c_1``.

Soundness (every conflict-free plan satisfies ``A`` or ``B``, so the split loses no
solution; it uses times and cells only, so it holds for every cost vector and order).
Let ``tau_a`` be ``a``'s first time at ``c_k`` and ``tau_b`` ``b``'s first at ``c_1``;
if ``A`` fails then ``tau_a < t'_a`` and ``tau_a < t_b + k``, and likewise for ``B``.
``tau_a < t'_a`` means ``a`` entered ``c_k`` from inside, so (it started outside) it
entered the chain at ``c_1`` at some ``s_a`` and stayed in it during ``[s_a, tau_a]``;
``b`` likewise stayed in it during ``[s_b, tau_b]`` from ``c_k`` to ``c_1``. Number the
chain ``1..k``: on the overlap of the two intervals ``pos_a - pos_b`` starts ``<= 0`` and
ends ``>= 0`` and changes by at most 2 per step, so it is 0 (vertex conflict) or jumps
from -1 to 1 (swap): a conflict-free plan has disjoint intervals. If ``tau_a < s_b``,
``b`` enters at ``c_k`` after ``tau_a`` and needs ``k - 1`` more steps, so
``tau_b >= tau_a + k >= t_a + k``; otherwise ``tau_a >= t_b + k``. Either contradicts
the assumption, so ``A`` or ``B`` holds.

Both children exclude the current paths (checked), so the tree makes progress. Vertex
constraints bind a robot parked at its goal too, as everywhere in LCBS.

Corridor-target. When ``a``'s goal lies in the corridor, ``a`` crossing toward ``c_k``
parks there and never reaches ``c_k``, so the split above excludes nothing; likewise for
``b``. Then cut the chain: it ends at ``a``'s goal and starts at ``b``'s (where those lie
in it), and split on the cut chain ``c'_1 .. c'_m`` as above. The proof holds word for
word: it uses only that the chain's cells have two free neighbours each (so a robot
inside can only move along it), that neither robot starts in it, and the distances;
maximality is never used, and the cut chain is part of a corridor. ``B`` then reads "``b``
is not at its goal ``c'_1`` in ``[0, ...]``": ``b`` arrives there late, with the other
robot through.

Doors (``LcbsConfig.door_corridor``). Two robots passing a one-cell door between rooms in
opposite directions meet on the room cells on either side of it at least as often as in
the door itself, and there the rule above does not apply: the conflict is in no corridor,
so each split delays one robot by one step and the tree grows with the wait. With doors,
the split is taken on the *extended* chain ``x_1, c_1 .. c_k, x_2`` (``K = k + 2`` cells:
the corridor with the two cells outside it next to its ends, which may have any number of
neighbours), found from the conflict's cells or from a corridor cell next to one of them
that both current paths visit, with the same formulas on the extended chain: ``A``: ``a``
is not at ``x_2`` in ``[0, min(t'_a - 1, t_b + K - 1)]``, ``t'_a`` its distance to ``x_2``
with the edge ``c_k``-``x_2`` cut, ``t_b`` ``b``'s distance to ``x_1``; ``B`` likewise.
Where that split does not exclude both current paths and the conflict lies in the
corridor, the split on the corridor itself is tried next, so doors never lose a corridor
split the plain rule takes.

Soundness of the extended split (the proof above, with only the *interior* ``c_1 .. c_k``
of degree 2; neither robot starts in the interior, which is checked). If ``A`` fails,
``a``'s first arrival ``tau_a`` at ``x_2`` is before ``t'_a``, so its last step came from
``c_k`` (a first arrival uses no edge at ``x_2`` before, so one from elsewhere takes at
least ``t'_a``). Before that, ``a`` was in the interior since its last visit to ``x_1``
at ``s_a - 1`` (the interior's only exits are ``x_1`` and ``x_2``, and ``a`` started
outside it): on ``[s_a - 1, tau_a]`` its position along the extended chain (``x_1`` = 1
.. ``x_2`` = ``K``) is defined and moves by at most one per step, from 1 to ``K``.
Likewise ``b`` on ``[s_b - 1, tau_b]`` from ``K`` to 1. On the overlap of the two
intervals ``pos_a - pos_b`` starts ``<= 0`` (the later one is at its entry end) and ends
``>= 0`` (the earlier one to leave is at its exit end), so a conflict-free pair has
disjoint intervals. If ``tau_a < s_b - 1``, ``b`` walks from ``x_2`` to ``x_1`` after
``tau_a``: ``tau_b >= tau_a + K >= t_a + K``, against ``B``'s failure (``tau_b <= t_a + K
- 1``; ``t_a``: ``a``'s distance to ``x_2``); otherwise ``tau_a >= t_b + K``, against
``A``'s. So every conflict-free plan satisfies ``A`` or ``B``: the split loses no
solution whatever the costs, their order or zero-cost tiers (times and cells only). The
end cells' other neighbours never enter the argument, which is why the conflict may lie
on them. The cut chains of corridor-target keep an interior inside the extended chain's,
so the cut holds here too. Both children exclude the current paths (checked).
"""

from __future__ import annotations

from planner import _kernel
from planner.constraints import Constraint, Kind
from planner.grid import Grid

Side = tuple[Constraint, ...]


class CorridorIndex:
    """The corridors of a grid and cached step distances to their ends."""

    def __init__(self, grid: Grid) -> None:
        self.grid = grid
        self.nbrs = grid.neighbors
        self._chain: dict[int, tuple[int, ...] | None] = {}
        self._dist: dict[tuple[int, int], list[int]] = {}

    def steps(self, source: int, target: int, banned: int = -1, cap: int = 1 << 30) -> int:
        """``min(distance, cap)`` from ``source`` to ``target`` (:meth:`distance`; ``-1``:
        unreachable).

        >>> idx = CorridorIndex(Grid.from_strings(["...", ".@.", "..."]))
        >>> idx.steps(0, 8), idx.steps(0, 1, 0), idx.steps(0, 1, 2), idx.steps(0, 1, 0, 3)
        (4, 7, 1, 3)
        """
        d = self.distance(target, banned)[source]
        return d if d < cap else cap

    def chain(self, v: int) -> tuple[int, ...] | None:
        """The corridor ``(c_1 .. c_k)`` through ``v`` (``None``: ``v`` is in none)."""
        if v in self._chain:
            return self._chain[v]
        nbrs = self.nbrs
        out: tuple[int, ...] | None = None
        if len(nbrs[v]) == 2:
            ends = []
            cyclic = False
            for first in nbrs[v]:
                seq, prev, cur = [], v, first
                while len(nbrs[cur]) == 2 and cur != v:
                    seq.append(cur)
                    prev, cur = cur, nbrs[cur][0] if nbrs[cur][1] == prev else nbrs[cur][1]
                cyclic = cyclic or cur == v
                ends.append(seq)
            if not cyclic:
                out = (*reversed(ends[0]), v, *ends[1])
        self._chain[v] = out
        return out

    def distance(self, target: int, banned: int = -1) -> list[int]:
        """Step distance from every cell to ``target``, the edge ``banned``-``target`` cut."""
        key = (target, banned)
        d = self._dist.get(key)
        if d is None:  # breadth first, in the compiled kernel when it is on
            d = self._dist[key] = _kernel.step_distances(self.grid, target, banned)
        return d

    def split(
        self,
        a: int,
        b: int,
        cells: tuple[int, ...],
        starts: tuple[int, int],
        paths: tuple[tuple[int, ...], tuple[int, ...]],
        goals: tuple[int, int] | None = None,
        doors: bool = False,
    ) -> tuple[Side, Side] | None:
        """The corridor split of a conflict of ``a`` and ``b`` at ``cells``, or ``None``.

        ``cells``: the conflict's cell (vertex) or its two cells (swap); ``starts``,
        ``paths`` and ``goals`` are ``a``'s and ``b``'s. ``None`` when no corridor holds
        the conflict, a robot starts inside it, or the current paths do not violate both
        sides. With ``goals``, a robot whose goal lies in the corridor ends its crossing
        there (corridor-target, module docstring). With ``doors``, the split is on the
        extended chain, and also for a conflict next to a corridor (*Doors*).
        """
        chain = None
        for v in cells:
            chain = self.chain(v)
            if chain is not None:
                break
        inside = chain is not None
        if not inside and doors:  # a corridor next to the conflict (module docstring)
            chain, cells = self.door(cells, paths)
        if chain is None or starts[0] in chain or starts[1] in chain:
            return None
        chains: list[tuple[int, ...]] = []
        if doors:  # with its two end cells first: ``x_1, c_1 .. c_k, x_2``
            ext = self.extended(chain)
            chains += [] if ext is None else [ext]
        chains += [chain] if inside else []
        for ch in chains:
            for ra, rb in ((a, b), (b, a)):
                ia, ib = (0, 1) if ra == a else (1, 0)
                sub: tuple[int, ...] | None = ch
                if goals is not None:  # corridor-target: cut the chain at goals inside it
                    sub = _cut(ch, goals[ia], goals[ib], cells)
                if sub is None:
                    continue
                sides = self._split(ra, rb, sub, (starts[ia], starts[ib]), (paths[ia], paths[ib]))
                if sides is not None:
                    return sides if ra == a else (sides[1], sides[0])
        return None

    def door(
        self, cells: tuple[int, ...], paths: tuple[tuple[int, ...], tuple[int, ...]]
    ) -> tuple[tuple[int, ...] | None, tuple[int, ...]]:
        """A corridor next to ``cells`` that both paths pass, and its cells next to them
        (``(None, cells)``: none)."""
        for v in cells:
            for w in self.nbrs[v]:
                chain = self.chain(w)
                if chain is not None and w in paths[0] and w in paths[1]:
                    return chain, (w,)
        return None, cells

    def extended(self, chain: tuple[int, ...]) -> tuple[int, ...] | None:
        """``(x_1, c_1 .. c_k, x_2)``: ``chain`` with the cells outside it next to its ends
        (``None`` when those are one cell: the chain closes a loop)."""
        nbrs = self.nbrs
        if len(chain) == 1:
            x1, x2 = nbrs[chain[0]]
        else:
            x1 = next(w for w in nbrs[chain[0]] if w != chain[1])
            x2 = next(w for w in nbrs[chain[-1]] if w != chain[-2])
        return None if x1 == x2 else (x1, *chain, x2)

    def _split(
        self,
        ra: int,
        rb: int,
        chain: tuple[int, ...],
        starts: tuple[int, int],
        paths: tuple[tuple[int, ...], tuple[int, ...]],
    ) -> tuple[Side, Side] | None:
        """The split for ``ra`` crossing ``chain`` toward its last cell and ``rb`` toward
        its first: (``ra``'s side, ``rb``'s side), or ``None``."""
        k = len(chain)
        c1, ck = chain[0], chain[-1]
        if k > 1:  # the cell from which each end is entered from inside
            inner_k, inner_1 = chain[-2], chain[1]
        elif len(self.nbrs[c1]) == 2:
            inner_k, inner_1 = self.nbrs[c1][0], self.nbrs[c1][1]
        else:
            return None  # not a corridor cell (a corridor's cells have two neighbours)
        end_a, in_a, end_b, in_b = ck, inner_k, c1, inner_1
        if end_a not in paths[0] or end_b not in paths[1]:
            return None  # a current path never at its end: that side excludes nothing
        fa, fb = paths[0].index(end_a), paths[1].index(end_b)
        if fa > fb + k - 1 or fb > fa + k - 1:
            # a side needs its robot at its end by the other's distance (at most its path's
            # first arrival) + k - 1: one of them is not, so no split (and no distances)
            return None
        if not fa or not fb or paths[0][fa - 1] != in_a or paths[1][fb - 1] != in_b:
            # a side needs its robot's first arrival before its detour's distance, so
            # entered from inside (a first arrival from elsewhere takes the detour)
            return None
        ta = self.steps(starts[0], end_a)
        tb = self.steps(starts[1], end_b)
        if ta < 0 or tb < 0:
            return None
        # the detours only matter below the other's distance + k (then ``min`` takes that)
        ta2 = self.steps(starts[0], end_a, in_a, tb + k)
        tb2 = self.steps(starts[1], end_b, in_b, ta + k)
        # an unreachable detour (-1) bounds nothing: the range is then t + k - 1
        hi_a = tb + k - 1 if ta2 < 0 else min(ta2 - 1, tb + k - 1)
        hi_b = ta + k - 1 if tb2 < 0 else min(tb2 - 1, ta + k - 1)
        if hi_a < 0 or hi_b < 0:
            return None
        if not (_visits(paths[0], end_a, hi_a) and _visits(paths[1], end_b, hi_b)):
            return None
        side_a = tuple(Constraint(Kind.VERTEX, ra, t, end_a, other=rb) for t in range(hi_a + 1))
        side_b = tuple(Constraint(Kind.VERTEX, rb, t, end_b, other=ra) for t in range(hi_b + 1))
        return side_a, side_b


def _cut(
    chain: tuple[int, ...], goal_a: int, goal_b: int, cells: tuple[int, ...]
) -> tuple[int, ...] | None:
    """``chain`` (``a`` crossing toward its end) cut so that it ends at ``a``'s goal and
    starts at ``b``'s where those lie in it, or ``None`` when the conflict falls outside.

    >>> _cut((1, 2, 3, 4, 5), 4, 2, (3,)), _cut((1, 2, 3), 9, 9, (2,)), _cut((1, 2, 3), 1, 9, (2,))
    ((2, 3, 4), (1, 2, 3), None)
    """
    lo, hi = 0, len(chain) - 1
    if goal_a in chain:
        hi = chain.index(goal_a)
    if goal_b in chain:
        lo = chain.index(goal_b)
    at = [chain.index(v) for v in cells if v in chain]
    if lo > hi or not at or min(at) < lo or max(at) > hi:
        return None
    return chain[lo : hi + 1]


def _visits(path: tuple[int, ...], v: int, hi: int) -> bool:
    """Is the robot of ``path`` (parked at its end afterwards) at ``v`` at a time ``<= hi``?"""
    end = len(path) - 1
    if any(path[t] == v for t in range(min(hi, end) + 1)):
        return True
    return hi > end and path[end] == v
