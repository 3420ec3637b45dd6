"""LCBS's conflict evaluation: cardinality, symmetry splits and the node's lower bound.

Before a CT node is split, the children of its first ``max_evaluated`` conflicts are
replanned (ICBS, Boyarski et al. 2015): a side whose cost rises is *cardinal* for it. A
conflict that is not cardinal may instead be split by barriers (rectangle reasoning,
:mod:`planner.cbs.rectangle`) or corridor ranges (:mod:`planner.cbs.corridor`) when that
split ranks higher; both are sound for every cost vector and order (argued there). The
node's heuristic ``h`` (CBSH) is the sum, over a matching of cardinal conflicts, of the
cheaper side's bound increase, raised by the pairwise bound (WDG's edge weight, Li et al.
IJCAI 2019) where the strategy gives one; with ``LcbsConfig.wdg`` it is instead the
edge-weighted minimum vertex cover of the weighted dependency graph (:mod:`planner.cbs.wdg`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Protocol

from planner.cbs.conflicts import Conflict, Side
from planner.cbs.corridor import CorridorIndex
from planner.cbs.cost_corridor import CostCorridor, CostCorridors
from planner.cbs.disjoint import breaks_pin
from planner.cbs.lex_low import LexLowLevel, Replan
from planner.cbs.lexconfig import LcbsConfig
from planner.cbs.mdd import MddCache, node_mdd, side_cardinal
from planner.cbs.mutex import mutex_sides
from planner.cbs.node import CTNode
from planner.cbs.rectangle import rectangle_split
from planner.cbs.tiers import tier_cardinality
from planner.cbs.wdg import Tiers, wdg_bound
from planner.constraints import Kind

#: the bound of a node that contains a pair with no joint plan
INFEASIBLE_PAIR = -1


@dataclass(frozen=True)
class Eval:
    """Both children of one split of ``conflict`` and what they cost."""

    conflict: Conflict
    cons: tuple[Side, Side]
    plans: tuple[Replan | None, Replan | None]
    deltas: tuple[int | None, int | None]  #: cost increase per side; None: side infeasible
    bounds: tuple[int | None, int | None]  #: lower-bound increase per side (>= 0)
    rectangle: bool = False  #: split by barriers instead of the conflict's own constraints
    corridor: bool = False  #: split by corridor ranges (planner.cbs.corridor)
    mutex: bool = False  #: split by mutex-derived constraints (planner.cbs.mutex)
    #: classified from MDDs only (:func:`mdd_eval`): ``deltas`` and ``bounds`` say no more
    #: than the cardinality (0 or 1) and ``plans`` are not computed yet
    lazy: bool = False
    #: split by a cost corridor (planner.cbs.cost_corridor): ``A``, ``B`` and maybe ``R``
    cost_corridor: CostCorridor | None = None
    plain: Eval | None = None  #: with ``cost_corridor``: the split it replaced
    #: with ``cost_corridor``: ``R``'s key over the node's ``lb_total`` (packed)
    floor: int = 0
    #: with ``LcbsConfig.tier_priority``: the cardinality per tier (planner.cbs.tiers)
    tiers: tuple[int, ...] = ()
    #: :func:`matching_bound`'s weight of this conflict once known (at most one entry; a
    #: fresh box per object, never copied by ``replace``). The evaluation's memo key holds
    #: the two robots' cids and bounds, all the pairwise bound reads, so the weight is the
    #: same on every node that shares the evaluation
    weight: list[int] = field(default_factory=list, init=False, compare=False, repr=False)

    @cached_property
    def cardinality(self) -> int:
        """2 cardinal, 1 semi-cardinal, 0 non-cardinal."""
        return sum(1 for d in self.deltas if d is None or d > 0)

    #: with ``LcbsConfig.semi_increase``: a semi-cardinal split ranks by its costly side
    semi: bool = False

    @cached_property
    def rank(self) -> tuple[tuple[int, ...], int, int, int]:
        """:func:`priority` (kept: a memoised evaluation is ranked on many nodes).

        ``(tiers, cardinality, infeasible, increase)``: a cardinal split ranks by its
        cheaper side's increase; with ``semi``, a semi-cardinal one by its costly side's
        (an infeasible side, or a lazy evaluation's unknown side, ranks above any
        increase: for a lazy one the most it can be, so :func:`resolve_lazy` still picks
        the split full evaluation would).
        """
        card = self.cardinality
        if card == 2:
            return (self.tiers, 2, 0, min(d for d in self.deltas if d is not None))
        if card == 1 and self.semi:
            costly = next(d for d in self.deltas if d is None or d > 0)
            if costly is None or self.lazy:
                return (self.tiers, 1, 1, 0)
            return (self.tiers, 1, 0, costly)
        return (self.tiers, card, 0, 0)


#: what :func:`classify` reads of a node for one conflict (:func:`classify_key`)
ClassifyKey = tuple[object, ...]


class LexSearch(Protocol):
    """What the evaluation needs of the LCBS strategy (:class:`planner.cbs.lex.LexSearch`)."""

    config: LcbsConfig
    low: LexLowLevel
    width: int  #: the grid's
    corridors: CorridorIndex
    cost_corridors: CostCorridors
    mdds: MddCache
    #: :func:`classified`'s memo: key -> (evaluation, the paths the key names)
    classified: dict[ClassifyKey, tuple[Eval | None, list[object]]]

    #: pairwise optima by the two robots' constraint-list ids (``None``: no joint plan)
    pair_cache: dict[tuple[int, int], int | None]

    def split(self, c: Conflict) -> tuple[Side, Side]: ...
    def pair_increase(self, node: CTNode, a: int, b: int) -> int | None: ...


def pair_key(node: CTNode, a: int, b: int) -> tuple[int, int]:
    """The key of singletons ``a`` and ``b``'s pairwise optimum in ``LexSearch.pair_cache``:
    their constraint lists' ids, the lower robot first."""
    if a > b:
        a, b = b, a
    return (node.cids[a], node.cids[b])


def priority(e: Eval) -> tuple[tuple[int, ...], int, int, int]:
    """Most cardinal first; among cardinal ones the costliest to resolve, among
    semi-cardinal ones (``LcbsConfig.semi_increase``) the one whose costly side costs most
    (``e.tiers`` first: :mod:`planner.cbs.tiers`). Which split is taken never changes
    what LCBS returns: every split is complete and the keys stay lower bounds."""
    return e.rank


def prefer(rect: Eval, plain: Eval) -> bool:
    """Split by the rectangle's barriers instead of the conflict's own constraints?"""
    return priority(rect) > priority(plain)


def evaluate(s: LexSearch, node: CTNode) -> bool:
    """Classify conflicts by replanning each side; set the lower bound ``node.h``.

    Returns False when some conflict cannot be resolved on either side. Each conflict
    is classified once per distinct input over the whole tree (:func:`classified`).
    """
    cfg = s.config
    evals: list[Eval] = []
    ordered = sorted(node.conflicts, key=lambda c: (c.t, c.kind is not Kind.RANGE))
    for c in ordered[: max(1, cfg.max_evaluated)]:
        e = classified(s, node, c)
        if e is None:
            return False
        evals.append(e)
    if cfg.mdd_cardinality and not resolve_lazy(s, node, evals):  # lazy: from mdd_eval only
        return False
    node.evals = evals
    if cfg.heuristic:
        h = wdg_heuristic(s, node, evals) if cfg.wdg else matching_bound(s, node, evals)
        if h == INFEASIBLE_PAIR:
            return False
        node.h = h
    if cfg.cost_corridor:
        # tried on the conflict the node would split only: two replans per node, not 128
        at = max(range(len(evals)), key=lambda i: priority(evals[i]))
        e = evals[at]
        if e.conflict.kind is not Kind.RANGE and not e.corridor:
            cc = _cost_corridor(s, node, e.conflict, e)
            if cc is None:
                return False
            evals[at] = _waits(s, node, cc, evals)  # node.evals is this list
    return True


def classify(s: LexSearch, node: CTNode, c: Conflict) -> Eval | None:
    """The split of ``c`` the node would take, with its children evaluated: the standard
    one, or a rectangle, mutex or corridor split where it ranks higher (``None``: a
    sound split with both sides empty, so the node's subtree holds no solution)."""
    cfg = s.config
    sides = s.split(c)
    e = mdd_eval(s, node, c, sides) if cfg.mdd_cardinality else None
    if e is None:
        e = eval_split(s, node, c, sides)
    if e is None:
        return None
    if cfg.rectangle and e.cardinality < 2:
        rect = rectangle_split(s.width, s.low.starts, s.low.goals, node.paths, c)
        if rect is not None:
            e = better(e, eval_split(s, node, c, rect, rectangle=True))
    if (
        e is not None
        and cfg.mutex
        and (e.cardinality < 2 or cfg.mutex_cardinal)
        and split_before(node, c) >= cfg.mutex_after
    ):
        steps = s.corridors.distance
        mx = mutex_sides(s.mdds, s.low, steps, node, c, cfg.mdd_limit)
        if mx is not None:
            e = better(e, eval_split(s, node, c, mx, mutex=True), cfg.mutex_cardinal)
    if e is None:
        return None
    if cfg.corridor and c.kind is not Kind.RANGE:
        cells = (c.v,) if c.kind is Kind.VERTEX else (c.u, c.v)
        starts = s.low.starts
        cor = s.corridors.split(
            c.a,
            c.b,
            cells,
            (starts[c.a], starts[c.b]),
            (node.paths[c.a], node.paths[c.b]),
            (s.low.goals[c.a], s.low.goals[c.b]),
            cfg.door_corridor,
        )
        if cor is not None:
            r = eval_split(s, node, c, cor, corridor=True)
            if r is None:
                return None
            if priority(r) >= priority(e):
                e = r
    return e


def classify_key(s: LexSearch, node: CTNode, c: Conflict) -> tuple[ClassifyKey, list[object]]:
    """Everything :func:`classify` reads of ``node`` for ``c``, and the paths it names.

    For each of the two groups of ``c``, per member: its constraint list's identity
    (``cids``: the replan cache and the MDDs are keyed by it), its path (by identity),
    cost and bound; and the count of splits between the two groups (``pairs``, for
    mutex). The rest :func:`classify` reads are the problem and caches keyed by these.
    The paths are returned so that a memo holding the key keeps them alive (an
    identity is then never reused for another path).
    """
    a, b = c.a, c.b
    groups, paths = node.groups, node.paths
    ga, gb = groups[a], groups[b]
    pk = (ga, gb) if ga < gb else (gb, ga)
    pairs = node.pairs.get(pk, 0)
    head = (c.kind, a, b, c.t, c.v, c.u, pairs)
    if ga == a and gb == b:  # two singletons
        pa, pb = paths[a], paths[b]
        cids, lbs, costs = node.cids, node.lbs, node.costs
        key = (*head, cids[a], cids[b], id(pa), id(pb), lbs[a], lbs[b], costs[a], costs[b])
        return key, [pa, pb]
    members = s.low.group_index.members
    inside = members(groups, ga) + members(groups, gb)
    kept: list[object] = [paths[x] for x in inside]
    rows = tuple((x, node.cids[x], id(paths[x]), node.lbs[x], node.costs[x]) for x in inside)
    return (*head, ga, gb, rows), kept


def classified(s: LexSearch, node: CTNode, c: Conflict) -> Eval | None:
    """:func:`classify`, memoised over the whole tree by :func:`classify_key`.

    Equal keys give equal evaluations (the replan cache never forgets, so even the
    plans are the same objects): the search expands exactly the nodes it would without
    the memo. Most conflicts of a CT node are its parent's, untouched by the split, and
    the same pairs meet on many branches with the same paths.
    """
    key, kept = classify_key(s, node, c)
    hit = s.classified.get(key)
    if hit is not None:
        return hit[0]
    e = classify(s, node, c)
    s.classified[key] = (e, kept)
    return e


def _waits(s: LexSearch, node: CTNode, e: Eval, evals: list[Eval]) -> Eval:
    """``e`` with ``R``'s floor set, or the split it replaced where ``R`` would not wait
    behind the node in a tier above the last (it would soon come out of OPEN and search
    ``A``'s and ``B``'s plans again); the node's bound stays valid either way.

    In ``R``'s plans one robot of the pair pays at least ``rest`` more, so the matching
    bound holds there with that conflict weighing at least ``rest``.
    """
    cc = e.cost_corridor
    if cc is None or cc.rest is None:
        return e
    rest = cc.rest
    if s.config.heuristic:
        at_least = replace(e, deltas=(rest, rest), bounds=(rest, rest))
        h = matching_bound(s, node, [at_least if x is e else x for x in evals])
        rest = max(rest, h)
    bits = s.cost_corridors.env.packing.bits
    if node.lb_total + rest >> bits <= node.lb_total + node.h >> bits:
        return e if e.plain is None else e.plain
    return replace(e, floor=rest)


def _cost_corridor(s: LexSearch, node: CTNode, c: Conflict, e: Eval) -> Eval | None:
    """``e``, or the cost-corridor split of ``c`` where one applies and ranks at least as
    high (``None``: a sound split with both sides empty and no ``R``: no solution)."""
    a, b = c.a, c.b
    if node.groups[a] != a or node.groups[b] != b:
        return e  # per-robot bounds: singletons only
    cells = (c.v,) if c.kind is Kind.VERTEX else (c.u, c.v)
    starts, goals = s.low.starts, s.low.goals
    cc = s.cost_corridors.split(
        (a, b),
        c.t,
        cells,
        (starts[a], starts[b]),
        (goals[a], goals[b]),
        (node.paths[a], node.paths[b]),
        (node.lbs[a], node.lbs[b]),
    )
    if cc is None or cc.mark in node.done:
        return e
    r = eval_split(s, node, c, cc.sides)
    if r is None:
        return None if cc.rest is None else e
    if cc.rest is not None:  # R's increase is at least rest: cap the sides' by it (matching)
        capped = tuple(None if x is None else min(x, cc.rest) for x in r.bounds)
        r = replace(r, bounds=(capped[0], capped[1]))
    r = replace(r, cost_corridor=cc, plain=e)
    return r if priority(r) >= priority(e) else e


def better(e: Eval, r: Eval | None, ties: bool = False) -> Eval | None:
    """``r`` (a symmetry split of ``e``'s conflict) where :func:`prefer` ranks it above ``e``
    (``ties``: or level with it), else ``e``; ``None`` when ``r``'s sound split has both
    sides empty (no solution)."""
    if r is None:
        return None
    return r if prefer(r, e) or (ties and priority(r) == priority(e)) else e


def split_before(node: CTNode, c: Conflict) -> int:
    """How often the groups of ``c``'s robots were split apart on ``node``'s branch."""
    ga, gb = node.groups[c.a], node.groups[c.b]
    return node.pairs.get((min(ga, gb), max(ga, gb)), 0)


def mdd_eval(s: LexSearch, node: CTNode, c: Conflict, sides: tuple[Side, Side]) -> Eval | None:
    """The cardinality of splitting ``c`` by ``sides``, from the robots' cost MDDs.

    A side is cardinal iff no path of its robot's cost MDD satisfies it
    (:func:`planner.cbs.mdd.side_cardinal`), which is iff replanning with it raises the
    robot's cost or finds no path: the MDD holds every optimal path under the node's
    constraints (exact low level only, see :func:`planner.cbs.mdd.node_mdd`). ``None``
    (replan instead) when both sides are cardinal, since their increases rank the split
    and make the bound, or when an MDD is unavailable. Otherwise a *lazy* evaluation
    whose cardinality is exact; its children are replanned only if it is chosen.
    """
    size = s.low.size
    cards = []
    for side in sides:
        m = node_mdd(s.mdds, s.low, node, side[0].agent, s.config.mdd_limit)
        if m is None:
            return None
        cards.append(1 if side_cardinal(m, side, size) else 0)
    if cards[0] and cards[1]:
        return None
    flags = (cards[0], cards[1])
    return Eval(c, sides, (None, None), flags, flags, lazy=True, semi=s.config.semi_increase)


def resolve_lazy(s: LexSearch, node: CTNode, evals: list[Eval]) -> bool:
    """Replan the children of lazy evaluations until the one that ranks first is real.

    The strategy splits by ``max(evals, key=priority)``; a lazy evaluation's priority is
    exact (its cardinality is below 2), or with ``semi_increase`` at least its exact one
    (:attr:`Eval.rank`), so the chosen split is the one full evaluation would choose.
    False when a replanned split has both sides empty.
    """
    while evals:
        i = max(range(len(evals)), key=lambda j: evals[j].rank)
        e = evals[i]
        if not e.lazy:
            return True
        real = eval_split(s, node, e.conflict, e.cons)
        if real is None:
            return False
        evals[i] = real
    return True


def eval_split(
    s: LexSearch,
    node: CTNode,
    c: Conflict,
    cons: tuple[Side, Side],
    rectangle: bool = False,
    corridor: bool = False,
    mutex: bool = False,
) -> Eval | None:
    """Both children of splitting ``c`` by ``cons``; ``None`` when both are empty."""
    # a side against a pin of its robot (planner.cbs.disjoint) has no plan: no search
    p0, p1 = (None if breaks_pin(node, side) else s.low.replan(node, side) for side in cons)
    plans = (p0, p1)
    if plans[0] is None and plans[1] is None:
        return None
    deltas: list[int | None] = []
    bounds: list[int | None] = []
    for p in plans:
        if p is None:
            deltas.append(None)
            bounds.append(None)
        else:  # p.members is the replanned group, the same in the node
            deltas.append(p.cost - sum(node.costs[i] for i in p.members))
            bounds.append(p.lb - sum(node.lbs[i] for i in p.members))
    pk = s.low.env.packing
    tiers = tier_cardinality(pk.bits, pk.width, deltas) if s.config.tier_priority else ()
    return Eval(
        c,
        cons,
        plans,
        (deltas[0], deltas[1]),
        (bounds[0], bounds[1]),
        rectangle,
        corridor,
        mutex,
        tiers=tiers,
        semi=s.config.semi_increase,
    )


def wdg_heuristic(s: LexSearch, node: CTNode, evals: list[Eval]) -> int:
    """WDG's bound (:mod:`planner.cbs.wdg`), its pairwise edges from ``s.pair_increase``."""
    pair = (lambda a, b: s.pair_increase(node, a, b)) if s.config.pairwise else None
    h = wdg_bound(node, evals, Tiers.of(s.low.env.packing), pair)
    return INFEASIBLE_PAIR if h is None else h


def matching_bound(s: LexSearch, node: CTNode, evals: list[Eval]) -> int:
    """Sum over a matching of cardinal conflicts of the cheaper side's increase.

    Each conflict of the matching forces one of its two groups to pay at least that
    side's increase; the groups of a matching are disjoint, so the increases add up.
    """
    cands = []
    pairwise = s.config.pairwise
    groups = node.groups
    for e in evals:
        if e.cardinality < 2:
            continue
        a, b = e.conflict.a, e.conflict.b
        singles = groups[a] == a and groups[b] == b
        box = e.weight
        if box and singles:
            w = box[0]
        else:
            w = max(0, min(x for x in e.bounds if x is not None))
            if pairwise and singles:
                pw = s.pair_increase(node, a, b)
                w = INFEASIBLE_PAIR if pw is None else max(w, pw)
                # a pair skipped for the budget share is not cached, nor its weight
                if pair_key(node, a, b) in s.pair_cache:
                    box.append(w)
            elif singles:
                box.append(w)
        if w == INFEASIBLE_PAIR:
            return INFEASIBLE_PAIR
        if w > 0:
            cands.append((w, groups[a], groups[b]))
    cands.sort(key=lambda x: -x[0])
    used: set[int] = set()
    h = 0
    for w, ga, gb in cands:
        if ga in used or gb in used:
            continue
        used.add(ga)
        used.add(gb)
        h += w
    return h
