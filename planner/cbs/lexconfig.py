"""LCBS's configuration: the tuning knobs and where the low level ranks conflicts.

Kept apart from the search (:mod:`planner.cbs.lex`) so that the strategy and its entry
point (:mod:`planner.lcbs`, which re-exports these names) share one definition.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from planner.lastar import LowLevelEnv
from planner.problem import MapfProblem


class ConflictRank(Enum):
    """Where the low level ranks conflicts with the other agents' paths.

    ``EXACT``: they only break ties between paths of equal cost. ``RELAXED``: above the last
    tier of the order (module docstring); it pays where that tier is zero on most cells,
    so relaxed paths seldom cost more, and loses where every move costs something in it
    (random 1-5 layers: more CT nodes, see docs/benchmarks.md). ``AUTO``: ``RELAXED`` when
    the last tier is zero on at least half of the free cells, else ``EXACT``.
    """

    EXACT = "exact"
    RELAXED = "relaxed"
    AUTO = "auto"


#: AUTO relaxes when at least this share of free cells costs nothing in the last tier
AUTO_FREE_SHARE = 0.5


@dataclass(frozen=True)
class LcbsConfig:
    """Tuning knobs; the defaults are what ``bench/`` measured best.

    :meth:`plain` is the paper's plain LCBS (Alg. 4 with LA*, first conflict, none of the
    later speed-ups), the baseline every technique is measured against.
    """

    #: on zero-cost plateaus of the leading objective, merge two (meta-)agents after this
    #: many splits between them on one branch (any finite value keeps LCBS finite; 5
    #: measured best over the paper domains and the small plateau instances of the tests)
    merge_threshold: int = 5
    #: a merged node keeps its parent's key as a floor (planner.cbs.merge, *Floor*): the
    #: merge drops the members' mutual constraints, so its joint plan may cost less than
    #: the parent's bound, and the search would climb back over ground it had covered
    merge_floor: bool = True
    #: with strictly positive leading costs (module docstring, *Termination*) the per-branch
    #: count is not needed and not used; instead a pair of member sets is merged once it has
    #: been split this many times over the whole tree (MA-CBS's global count), only so that
    #: an unsolvable instance is proved (``None``: never merge; it then runs to the budget).
    #: High: any finite value proves it, and each merge costs. At 1024 the most split pairs
    #: of random-32-32-10 with 3 objectives and 30 robots merged after ~5 s, and the merged
    #: pairs' joint searches then took 60 % of the solve (docs/benchmarks.md, mo3b)
    tree_merge_threshold: int | None = 16384
    #: with strictly positive leading costs: after this many splits of a pair over the
    #: whole tree, check once whether the pair alone has a joint plan (module docstring)
    pair_check_threshold: int | None = 64
    #: on a problem whose whole joint search is small (``(5 * free cells) ** robots`` at most
    #: :data:`planner.cbs.lex.TEAM_WORK`), once the tree has expanded this many nodes,
    #: plan every robot as one meta-agent (exact joint A*): it returns the
    #: optimum or proves that none exists, where a small unsolvable instance (say three
    #: robots that must pass in a star of four cells) would otherwise need the whole-tree
    #: merges of every pair, one after another, to be proved (``None``: never)
    team_check_threshold: int | None = 64
    #: with ``team_check_threshold``, beyond the small problems: on teams of at most
    #: :data:`planner.cbs.team.TEAM_AGENTS` robots, try the whole team's joint A* within an
    #: allowance that doubles with the solve's own spending (planner.cbs.team; on: it
    #: solved 85 of 86 small zero-lead draws that ran out of budget without it,
    #: docs/benchmarks.md)
    team_budgeted: bool = True
    #: CBSH-style lower bound from a matching of cardinal conflicts
    heuristic: bool = True
    #: with ``heuristic``: WDG's bound instead of the matching, the edge-weighted minimum
    #: vertex cover of the weighted dependency graph (Li et al. IJCAI 2019; every evaluated
    #: conflicting pair of singletons gets a pairwise edge; see planner.cbs.wdg)
    wdg: bool = False
    bypass: bool = True
    target_reasoning: bool = True
    #: conflicts per node whose children are evaluated (for cardinality and the bound)
    max_evaluated: int = 64
    #: weighted pairwise dependency bound (Li et al. IJCAI 2019): solve a conflicting pair
    #: alone with a small CBS and use its exact joint increase (or that CBS's lower bound)
    pairwise: bool = True
    #: low-level expansion budget of each pairwise sub-search
    pairwise_expansions: int = 2_000
    #: stop starting new pairwise sub-searches once they have used this share of all
    #: low-level expansions (their cached bounds still count): where the bound does not
    #: cut the tree, it no longer costs more than the search it is meant to shorten
    pairwise_share: float = 0.25
    #: with more than one objective in the order, the pairwise sub-searches' expansion
    #: budget and share instead of the two above (``None``: the same). The main search of
    #: lexicographic costs spends few low-level expansions (its replans hit the cache)
    #: and most of its time in the tree, so a share of those starved the bound; on
    #: random-32-32-10 and empty-32-32 with three 1-5 layers and 30 robots these cut the
    #: CT nodes 2-10x (docs/benchmarks.md, "Three objectives and the ladder's misses")
    pairwise_expansions_lex: int | None = 10_000
    pairwise_share_lex: float | None = 1.0
    #: answer a pairwise bound from an ancestor node's solved pair where that pair's optimal
    #: joint plan keeps the constraints added since (planner.cbs.pairs: then the optimum is
    #: the same), instead of a new sub-search (docs/benchmarks.md, "Three objectives at
    #: k=30 (mo3b)")
    pairwise_reuse: bool = True
    #: rectangle reasoning (barrier constraints, Li et al. AAAI 2019; see _rectangle)
    rectangle: bool = True
    #: corridor reasoning (range-like vertex constraints, Li et al. ICAPS 2020; see
    #: planner.cbs.corridor)
    corridor: bool = True
    #: the corridor split on the corridor with its two end cells, also for a conflict
    #: next to a corridor that both robots pass (a one-cell door between rooms;
    #: planner.cbs.corridor, *Doors*; measured in docs/benchmarks.md, "Generalised
    #: rectangles (door)")
    door_corridor: bool = True
    #: cost corridors (planner.cbs.cost_corridor): the corridor split on lanes made by
    #: costs, with a third child for the plans that leave the lane at a price. Off: on
    #: salp 35 (coral-sensitive) it tripled the CT nodes (its third child is searched
    #: again there), and on the warehouse human-traffic instance it did not raise the
    #: bound reached within equal low-level work (docs/benchmarks.md)
    cost_corridor: bool = False
    #: disjoint splitting of plain vertex/swap conflicts (Li et al. ICAPS 2019; see
    #: planner.cbs.disjoint): one agent pinned at the conflict in one child, barred in the
    #: other (on by default: fewer CT nodes and more solved, docs/benchmarks.md)
    disjoint: bool = True
    #: disjoint splitting also where the leading objective has zero-cost moves or waits.
    #: Off: there the per-branch merge count runs, a pinned child leaves the other robot's
    #: side of the conflict open, so pairs reach ``merge_threshold`` sooner; on salp 35
    #: (coral-sensitive, coral leading) it made 22 merges and timed out at 60 s where LCBS
    #: without it is optimal in 2 s (docs/benchmarks.md). Sound either way.
    disjoint_plateaus: bool = False
    #: classify a conflict from the two robots' MDDs (planner.cbs.mdd) before replanning
    #: its children; only the cardinal ones and the one split are then replanned (off:
    #: exact, but in Python slower than the compiled replans it saves; docs/benchmarks.md)
    mdd_cardinality: bool = False
    #: mutex propagation on the two robots' MDDs (Zhang et al. ICAPS 2020; see
    #: planner.cbs.mutex): a symmetric conflict is split by the mutex-derived constraints
    #: (on: it solved maze-32-32-2 instances that timed out without it, median time
    #: ratio 1.03 on the others, neutral where costs vary; docs/benchmarks.md)
    mutex: bool = True
    #: try mutex propagation on a pair's conflict only once the pair has been split this
    #: many times on the branch (symmetry shows as repeated splits of one pair; most
    #: first conflicts are not symmetric and their MDDs would cost for nothing)
    mutex_after: int = 1
    #: try mutex propagation on cardinal conflicts too, and split by it where it ranks
    #: level with the conflict's own split (CBSH2-RTC's ``MUTEX_C``: the symmetric
    #: conflicts of unit costs are cardinal; see planner.cbs.mutex, *Progress*)
    mutex_cardinal: bool = False
    #: states one MDD construction may expand before the techniques above give up on it
    mdd_limit: int = 5_000
    #: rank conflicts by their cardinality per tier first (planner.cbs.tiers): a split
    #: that raises the leading objective on one side goes before one that raises only a
    #: lower tier on both (the same order as ICBS's with one packed tier; on: fewer CT
    #: nodes with three objectives, docs/benchmarks.md)
    tier_priority: bool = True
    #: among semi-cardinal conflicts, split first the one whose costly side costs most
    #: (an infeasible side first of all), instead of the earliest: its costly child seldom
    #: comes out of OPEN, so the split is nearly free where it is taken, and taken high in
    #: the tree it is not taken again in every branch below (salp 35 coral-sensitive:
    #: 11,393 -> 4,710 CT nodes; planner.cbs.lex_eval.Eval.rank; docs/benchmarks.md)
    semi_increase: bool = True
    #: where conflict avoidance ranks in the low level (see ConflictRank)
    conflict_rank: ConflictRank = ConflictRank.AUTO
    horizon: int | None = None

    @classmethod
    def plain(cls, horizon: int | None = None) -> LcbsConfig:
        """Plain LCBS (paper Alg. 4): LA* low level, split the first conflict.

        No cardinal prioritisation (one conflict evaluated: the earliest), no lower bound,
        no bypass, no target, rectangle, corridor or mutex reasoning, no disjoint
        splitting, no team check, conflicts only as exact ties in LA*.
        Merging stays only where termination needs it: on zero-cost plateaus of the
        leading objective (``merge_threshold``), and with strictly positive leading costs
        only as the proof of an unsolvable instance (``tree_merge_threshold``, high).

        >>> LcbsConfig.plain().max_evaluated, LcbsConfig.plain().heuristic
        (1, False)
        """
        return cls(
            tree_merge_threshold=PLAIN_TREE_MERGE,
            team_check_threshold=None,
            team_budgeted=False,
            merge_floor=False,
            heuristic=False,
            bypass=False,
            target_reasoning=False,
            max_evaluated=1,
            pairwise=False,
            pairwise_reuse=False,
            rectangle=False,
            corridor=False,
            door_corridor=False,
            cost_corridor=False,
            disjoint=False,
            mdd_cardinality=False,
            mutex=False,
            tier_priority=False,
            semi_increase=False,
            conflict_rank=ConflictRank.EXACT,
            horizon=horizon,
        )


#: plain LCBS's whole-tree merge threshold (see ``LcbsConfig``)
PLAIN_TREE_MERGE = 1024


def positive_lead(problem: MapfProblem, lead: int) -> bool:
    """Does every move and every wait on a free cell cost something in objective ``lead``?"""
    cm, free = problem.costs, problem.grid.free_index
    return bool(np.all(cm.move_arrays[lead][free] > 0) and np.all(cm.wait_arrays[lead][free] > 0))


def relaxes(rank: ConflictRank, env: LowLevelEnv, problem: MapfProblem) -> bool:
    """Does ``rank`` relax the low level on this problem (see :class:`ConflictRank`)?"""
    if rank is ConflictRank.EXACT or not env.can_relax:
        return False
    if rank is ConflictRank.RELAXED:
        return True
    free = problem.grid.free_index
    if not free.size:
        return False
    # the last packed tier of entering each free cell (``env.last_tier`` of ``packing.move``)
    zero = int(np.count_nonzero(env.packing.tiers[0][free, -1] == 0))
    return zero >= AUTO_FREE_SHARE * free.size
