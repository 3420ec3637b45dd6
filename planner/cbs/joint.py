"""Joint moves of a group of robots searched as one state (a meta-agent).

Shared by the two joint searches of the CBS family: LCBS's joint lexicographic A*
(:func:`planner.cbs.lex_joint.plan_joint`) and MO-CBS's joint Pareto search
(:func:`planner.mocbs.pareto_joint`). A joint state is ``(positions, parked mask, time)``;
a member at its goal may *park* (final arrival) when its constraints allow it, and a parked
member stays and costs nothing.

>>> joint_moves((0, 1), [[(1, 5, 0), (0, 1, 0)], [(0, 5, 0), (1, 1, 0)]])
[((0, 1), 2, 0)]
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from planner.constraints import AgentConstraints, ConflictTable

#: one member's action: ``(cell, packed cost, conflicts with agents outside the group)``
Option = tuple[int, int, int]


def joint_moves(
    pos: tuple[int, ...], options: Sequence[Sequence[Option]]
) -> list[tuple[tuple[int, ...], int, int]]:
    """Every combination of member actions without vertex or swap conflicts between them.

    Each is ``(new positions, summed cost, summed conflicts)``.
    """
    out: list[tuple[tuple[int, ...], int, int]] = []
    k = len(pos)
    if k == 2:  # the common meta-agent: two plain loops
        p0, p1 = pos
        for u0, c0, n0 in options[0]:
            for u1, c1, n1 in options[1]:
                if u0 != u1 and not (u0 == p1 and u1 == p0):
                    out.append(((u0, u1), c0 + c1, n0 + n1))
        return out

    def rec(i: int, cur: list[int], cost: int, con: int) -> None:
        if i == k:
            out.append((tuple(cur), cost, con))
            return
        pi = pos[i]
        for u, c, n in options[i]:
            if any(cur[j] == u or (cur[j] == pi and u == pos[j]) for j in range(i)):
                continue
            cur.append(u)
            rec(i + 1, cur, cost + c, con + n)
            cur.pop()

    rec(0, [], 0, 0)
    return out


def park_options(
    pos: tuple[int, ...],
    mask: int,
    t: int,
    goals: Sequence[int],
    cons: Sequence[AgentConstraints],
    extra: Callable[[int], int] | None = None,
) -> list[tuple[int, int]]:
    """``(mask, extra)`` after parking any subset of the members that may park at ``t``.

    ``extra(i)``: what parking member ``i`` adds to the conflict count (LCBS: the other
    agents' later visits of its goal); the second item sums it over the newly parked.
    """
    opts = [(mask, 0)]
    for i, g in enumerate(goals):
        if mask >> i & 1 or pos[i] != g or not cons[i].may_finish(g, t):
            continue
        e = extra(i) if extra is not None else 0
        opts += [(m | (1 << i), c + e) for m, c in opts]
    return opts


def heuristic_sum(hs: Sequence[Sequence[int | None]], pos: tuple[int, ...], mask: int) -> int:
    """Sum of the unparked members' exact static cost-to-go (consistent: each is)."""
    total = 0
    for i, h in enumerate(hs):
        if not mask >> i & 1:
            hv = h[pos[i]]
            assert hv is not None
            total += hv
    return total


def member_options(
    pos: tuple[int, ...],
    mask: int,
    t: int,
    nbrs: Sequence[Sequence[int]],
    move: Sequence[int],
    wait: Sequence[int],
    hs: Sequence[Sequence[int | None]],
    cons: Sequence[AgentConstraints],
    table: ConflictTable | None = None,
) -> list[list[Option]] | None:
    """Per member its actions from ``pos`` at ``t`` (``None``: some member has none).

    A parked member stays for free; another one moves to a neighbour or waits, unless a
    constraint blocks it or the goal is unreachable from there. ``table``: count the
    conflicts of each action with the agents outside the group (LCBS).
    """
    options: list[list[Option]] = []
    for i, v in enumerate(pos):
        if mask >> i & 1:
            options.append([(v, 0, 0)])
            continue
        ci, hi = cons[i], hs[i]
        opts = [
            (
                u,
                wait[v] if u == v else move[u],
                0 if table is None else table.step_conflicts(v, u, t),
            )
            for u in (*nbrs[v], v)
            if hi[u] is not None and not ci.blocked(v, u, t)
        ]
        if not opts:
            return None
        options.append(opts)
    return options
