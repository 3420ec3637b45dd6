"""Cardinality per tier: which conflict to split first when costs are lexicographic.

ICBS (Boyarski et al. 2015) splits a *cardinal* conflict first (both children cost more),
then a *semi-cardinal* one. With packed lexicographic costs (:class:`planner.costs.Packing`)
"costs more" mixes the tiers: a conflict whose cheaper side pays one unit of the *last*
objective counts as cardinal, and ranks above one whose side pays in the *leading*
objective while the other side is free. Measured on random-32-32-10 with three 1-5 layers,
most splits were of the first kind: both children keep the node's leading cost, so both
must be expanded again while the leading bound stays where it is (docs/benchmarks.md,
"Three objectives and the ladder's misses (mo3)").

:func:`tier_cardinality` counts, per tier ``t`` (highest first), the sides of a split whose
packed cost increase is at least one unit of tier ``t`` (``1 << bits * (width - 1 - t)``),
or that have no plan at all. An increase in tier ``t`` partly paid back in lower tiers
(say ``(1, -5, 0)``) is a little less than one unit of ``t`` and counts from tier ``t + 1``
on; ranking by exact prefixes instead (``(1, -5, 0)`` counted in tier 0) expanded more CT
nodes on every instance where the two differed (docs/benchmarks.md). With
``LcbsConfig.tier_priority`` LCBS ranks conflicts by that vector first (lexicographically:
cardinal in the leading tier, then semi-cardinal there, then cardinal in the next tier,
...), then by the usual cardinality and increase (:func:`planner.cbs.lex_eval.priority`).

Guarantee: which conflict is split never changes what LCBS returns. Every split is
complete (each conflict-free plan of the node satisfies one of its children; each split's
argument is its own module's and does not depend on the choice), the keys stay lower
bounds, and termination rests on the per-branch and whole-tree split counts of pairs,
which count every split alike. With one packed tier the last entry is the cardinality, so
the order is ICBS's.

Two tiers of 8 bits: the first side pays one unit of the leading tier, the second four of
the second tier only; a side without a plan counts in every tier, a side that pays the
leading tier but saves in the second counts from the second:

>>> tier_cardinality(8, 2, [1 << 8, 4])
(1, 2)
>>> tier_cardinality(8, 2, [None, 0])
(1, 1)
>>> tier_cardinality(8, 2, [(1 << 8) - 5, (1 << 8) - 5])
(0, 2)
"""

from __future__ import annotations

from collections.abc import Sequence

from planner.budget import Budget
from planner.cbs.lexconfig import LcbsConfig


def tier_cardinality(bits: int, width: int, deltas: Sequence[int | None]) -> tuple[int, ...]:
    """Per tier ``t`` (highest first): the sides whose packed increase ``deltas[i]`` is at
    least one unit of tier ``t``, or which have no plan (``None``); see the module
    docstring. ``bits``, ``width``: the packing's."""
    out = []
    for t in range(width):
        unit = 1 << bits * (width - 1 - t)
        out.append(sum(1 for d in deltas if d is None or d >= unit))
    return tuple(out)


def pairwise_budget(
    config: LcbsConfig, objectives: int, spent: int, budget: Budget, cut: int = 0
) -> int:
    """Expansions the next pairwise sub-search may use (``0``: start none), for a problem
    with ``objectives`` objectives in its order, after the sub-searches spent ``spent`` of
    ``budget``'s expansions.

    ``LcbsConfig.pairwise_expansions`` while they used at most ``pairwise_share`` of all
    expansions; with several objectives ``pairwise_*_lex`` instead, and under an expansion
    cap they take at most half of it together (so that the tree keeps the other half). The
    ``pairwise_*_lex`` budgets hold only while the sub-searches stopped on their budget
    (``cut`` of ``spent``) used at most ``pairwise_share`` of all expansions: a pair with
    no joint plan under positive costs has an infinite tree, so without that rule every
    such pair ran its whole 10,000 expansions at every node (an infeasible 4x4 draw spent
    790,000 expansions there, 2,009 with the single-objective budget). Any budget keeps the
    bound admissible: a sub-search cut short returns its own lower bound, and a pair not
    searched adds nothing.

    >>> pairwise_budget(LcbsConfig(), 1, 0, Budget()), pairwise_budget(LcbsConfig(), 3, 0, Budget())
    (2000, 10000)
    >>> pairwise_budget(LcbsConfig(), 3, 9_000, Budget(max_expansions=20_000, expansions=12_000))
    1000
    >>> pairwise_budget(LcbsConfig(), 3, 9_000, Budget(expansions=30_000), cut=8_000)
    0
    """
    per, share = config.pairwise_expansions, config.pairwise_share
    lex = objectives > 1 and cut <= share * budget.expansions
    if lex:
        if config.pairwise_expansions_lex is not None:
            per = config.pairwise_expansions_lex
        if config.pairwise_share_lex is not None:
            share = config.pairwise_share_lex
    if spent > share * budget.expansions:
        return 0
    if lex and budget.max_expansions is not None:
        per = min(per, budget.max_expansions // 2 - spent)
    return max(per, 0)
