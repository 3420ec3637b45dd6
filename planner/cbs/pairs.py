"""Reuse of pairwise optima across CT nodes (``LcbsConfig.pairwise_reuse``).

The pairwise bound (WDG's edge weight, Li et al. IJCAI 2019) solves two singletons ``a``
and ``b`` alone under their constraint lists ``C_a``, ``C_b`` with a small LCBS
(:meth:`planner.cbs.lex.LexSearch.pair_increase`); its optimum ``V(C_a, C_b)`` is cached by
the lists' identities. A child adds one split side ``S`` to one robot, so its key is new
and the pair was searched again, although most such sides do not touch the pair's own
optimal joint plan. :class:`PairPlans` keeps, per solved pair, that plan, and answers a
new key from an ancestor's entry without a search:

*Guarantee.* Let ``C'_a = C_a + D`` (the constraints ``D`` pushed on ``C_a`` since, the
persistent list's tail being ``C_a``). If the cached optimal joint plan ``(P_a, P_b)`` of
``(C_a, C_b)`` has ``P_a`` satisfy every constraint of ``D``, then ``V(C'_a, C_b) =
V(C_a, C_b)``: the plan is feasible under the tighter lists, and no plan of the tighter
lists costs less than the optimum of the looser ones (their plans are a subset). This
holds for any cost vectors and order, since it compares the same plans' packed costs. If
``(C_a, C_b)`` has no joint plan at all, neither has ``(C'_a, C_b)``. Only exact entries
(sub-search ``optimal``) and proven-infeasible ones are reused; a bound from a sub-search
cut short is not (it would still be a bound, but a fresh search may give a higher one).

:func:`satisfies` reads constraints with the low level's semantics (a path parks at its
last cell for good; :class:`planner.constraints.AgentConstraints`):

>>> from planner.constraints import Constraint as C, Kind as K
>>> p = (3, 4, 5)
>>> satisfies(p, [C(K.VERTEX, 0, 1, 4)]), satisfies(p, [C(K.VERTEX, 0, 9, 5)])
(False, False)
>>> satisfies(p, [C(K.EDGE, 0, 0, 4, u=3)]), satisfies(p, [C(K.EDGE, 0, 1, 4, u=3)])
(False, True)
>>> satisfies(p, [C(K.RANGE, 0, 3, 5)]), satisfies(p, [C(K.RANGE, 0, 2, 4)])
(False, True)
>>> satisfies(p, [C(K.LENGTH, 0, 2)]), satisfies(p, [C(K.LENGTH, 0, 1)])
(False, True)
>>> satisfies(p, [C(K.POSITIVE, 0, 1, 4)]), satisfies(p, [C(K.POSITIVE, 0, 7, 4)])
(True, False)
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from planner.cbs.node import ConsList
from planner.constraints import Constraint, Kind

#: how many constraints back (per robot) an ancestor entry is looked for
REUSE_DEPTH = 8


def satisfies(path: Sequence[int], cons: Iterable[Constraint]) -> bool:
    """Does ``path`` (parking at its last cell for good) keep every constraint of ``cons``?"""
    last = len(path) - 1

    def at(t: int) -> int:
        return path[t] if t <= last else path[last]

    for c in cons:
        kind = c.kind
        if kind is Kind.VERTEX:
            if at(c.t) == c.v:
                return False
        elif kind is Kind.EDGE:
            if at(c.t) == c.u and at(c.t + 1) == c.v:
                return False
        elif kind is Kind.RANGE:
            if path[last] == c.v or any(path[t] == c.v for t in range(c.t, last + 1)):
                return False
        elif kind is Kind.LENGTH:
            if last <= c.t:
                return False
        elif at(c.t) != c.v:  # POSITIVE: pinned at v at time t
            return False
    return True


#: an entry: the pair's optimum (``None``: no joint plan) and its plan (``None``: none)
Entry = tuple[int | None, tuple[tuple[int, ...], tuple[int, ...]] | None]


class PairPlans:
    """Solved pairs by the robots and their two constraint lists' identities (module
    docstring; the robots too, since every robot's empty list is the same ``None``).

    The lists are held by the entries, so an identity is never reused for another list.
    """

    def __init__(self) -> None:
        self.entries: dict[tuple[int, int, int, int], tuple[Entry, ConsList, ConsList]] = {}
        self.reused = 0  #: answers given from an ancestor's entry

    def store(self, ab: tuple[int, int], ca: ConsList, cb: ConsList, entry: Entry) -> None:
        """Record the optimum of robots ``ab`` under ``(ca, cb)`` (exact or infeasible)."""
        self.entries[(ab[0], ab[1], id(ca), id(cb))] = (entry, ca, cb)

    def lookup(self, ab: tuple[int, int], ca: ConsList, cb: ConsList) -> Entry | None:
        """An entry valid for robots ``ab`` under ``(ca, cb)``, from its own or an
        ancestor's (or ``None``)."""
        a, b = ab
        hit = self.entries.get((a, b, id(ca), id(cb)))
        if hit is not None:
            return hit[0]
        for side in (0, 1):
            mine, other = (ca, cb) if side == 0 else (cb, ca)
            dropped: list[Constraint] = []
            cl = mine
            for _ in range(REUSE_DEPTH):
                if cl is None:
                    break
                dropped.append(cl[0])
                cl = cl[1]
                key = (a, b, id(cl), id(other)) if side == 0 else (a, b, id(other), id(cl))
                hit = self.entries.get(key)
                if hit is None:
                    continue
                (value, plan), _, _ = hit
                # the plan of a farther ancestor may differ, so the walk goes on after a miss
                if value is None or (plan is not None and satisfies(plan[side], dropped)):
                    self.reused += 1
                    entry: Entry = (value, plan)
                    self.store(ab, ca, cb, entry)
                    return entry
        return None
