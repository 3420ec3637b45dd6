"""The anytime planner's knobs and answers: :class:`AnytimeConfig` (how :func:`.lns.anytime`
searches), :class:`Progress` (one point of its curve) and :class:`AnytimeSolve` (its result
and how it got there)."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

from planner.anytime.bound import GROUP_SIZES
from planner.costs import Number
from planner.result import PlanResult

#: the deadline when neither a time limit nor an expansion cap is given (the loop is anytime)
DEFAULT_SECONDS = 10.0


class FirstPlan(str, Enum):
    """How the first plan is found."""

    LACAM = "lacam"  #: LaCAM + PIBT under the order, prioritised planning if it fails
    PRIORITIZED = "prioritized"  #: prioritised planning with LA* only


@dataclass(frozen=True)
class AnytimeConfig:
    #: robots released per LNS iteration; ``None``: :func:`neighbourhood_size` (4 on dense
    #: teams, else MAPF-LNS's 8)
    neighbourhood: int | None = None
    #: draw the size per iteration from :data:`.neighbourhood.SIZES` by ALNS weights
    #: (rewarded per LA* expansion) instead of the fixed :attr:`neighbourhood`
    adaptive_size: bool = False
    #: add to a neighbourhood the robots that cross a released robot's goal after its
    #: solo arrival (:func:`.neighbourhood.with_goal_crossers`), up to twice its size, when
    #: an ALNS roulette over {with, without} (rewarded like the kinds) says so; False: never.
    #: One run each, loaded machine, 60 s: warehouse/300/3 17.0 % -> 8.3 % always on, but
    #: random-32-32-10/400 77 % -> 107 % always on (dense: bigger neighbourhoods fail)
    goal_crossers: bool = True
    #: keep a neighbourhood's new paths when their total equals the old one (a plateau
    #: move; False: strict improvements only, as MAPF-LNS). random-32-32-10/400, loaded
    #: machine, 30M expansions: 13134 -> 12919 (seed 0), 13414 -> 12933 (seed 1); 60 s:
    #: 12958 -> 12807
    accept_ties: bool = True
    first: FirstPlan = FirstPlan.LACAM
    #: after a LaCAM plan, try prioritised planning in this share of the remaining budget
    #: and start LNS from whichever total is lower (0: off). An eighth: at 200 robots on
    #: random-32-32-10 it needed about 1.6 s of a 60 s budget; at 400 it fails in any share
    polish_share: float = 1 / 8
    #: ... and give it up once more robots than this share of the team found no path: on a
    #: dense team its repairs do not converge and the share is better spent on LNS
    #: (random-32-32-10, 400 robots: 7.4 s of a 60 s budget went on a failed polish)
    polish_failures: float = 1 / 8
    #: after a LaCAM plan, re-run LaCAM from other seeds in this share of the remaining
    #: budget, each run stopped once it cannot beat the best (:func:`.lacam.lacam_restarts`;
    #: 0: off). Off: with main's faster LNS (lns-gap) a tenth cost more than it gave
    #: (random-32-32-10/400, 60 s, one pair: 12 699 off against 13 244 at 1/10)
    restart_share: float = 0.0
    #: share of the remaining budget spent raising the bound by LCBS on groups or pairs
    #: of conflicting robots (0: off)
    pairwise_share: float = 0.1
    #: the group sizes of the bound's levels (:func:`.bound.group_bound`); empty: pairs
    #: over a matching only (:func:`.bound.pairwise_bound`). random-32-32-10, 400
    #: robots: 8740 with groups of 32 against the matching's 8658 (solo sum 8629); the
    #: bound keeps the larger of the two (:func:`.lns._raised_bound`)
    group_sizes: tuple[int, ...] = GROUP_SIZES
    max_pairs: int | None = 256  #: conflicting pairs solved at most for the matching
    #: raise the bound in the last ``pairwise_share`` of the budget rather than before LNS:
    #: LNS gains most in its first seconds (random-32-32-10/400: some 600 per second
    #: against 15-20 at 60 s), and the groups' LCBS took 2-4 s on the loaded machine
    bound_last: bool = True
    #: LA* expansions one LNS iteration may spend before it is given up, per free cell of
    #: the map (at least 100 000; ``None``: any). A fixed 100 000 gave up every iteration on
    #: warehouse-20-40-10-2-2 (38 756 free cells, 300 robots: no improvement in 60 s)
    iteration_expansions: int | None = 100
    seed: int = 0  #: seeds priority restarts, neighbourhoods and replanning orders
    gamma: float = 0.1  #: ALNS reaction factor
    #: first-plan priorities: smallest packed optimum first (see :mod:`.prioritized`);
    #: False: largest first
    shortest_first: bool = True


#: the share of the free cells a team must fill to count as dense for the neighbourhood size
DENSE = 0.25


def neighbourhood_size(robots: int, free_cells: int) -> int:
    """Robots released per LNS iteration by default: 4 when the team fills at least
    :data:`DENSE` of the free cells, else 8 (MAPF-LNS's default).

    Measured: random-32-32-10 with 400 robots (43 % of the free cells), at a fixed 25 M
    LA* expansions (load-free), 2/3/4/5/8/12 robots gave 12373/12345/12410/12616/13106/
    14026 (seed 0), 4 and 8 12410/13271 (seed 1), and 60 s pairs 13727/14360 and (through
    the bench) 12681/13229. warehouse-20-40-10-2-2 with 300 robots (0.8 %): 51821 (4)
    against 51823 (8) at 40 M, but one loaded 60 s pair 57995 (4) against 56615 (8): its
    larger neighbourhoods gain in larger steps, so sparse teams keep 8.

    >>> neighbourhood_size(400, 922), neighbourhood_size(300, 38756)
    (4, 8)
    """
    return 4 if robots >= DENSE * free_cells else 8


@dataclass(frozen=True)
class Progress:
    """One point of the anytime curve (objective order, layer units)."""

    seconds: float
    iteration: int
    total: tuple[Number, ...]
    lower_bound: tuple[Number, ...]
    gap: tuple[Number, ...]
    kind: str  #: ``first`` for the first plan, else the neighbourhood kind that improved
    #: which planner found the plan of a ``first`` point (``lacam``, ``prioritized``)
    planner: str = ""


@dataclass(frozen=True)
class AnytimeSolve:
    """The result and how the anytime search got there."""

    result: PlanResult
    trace: tuple[Progress, ...] = ()
    first_plan_seconds: float | None = None
    iterations: int = 0
    accepted: int = 0
    restarts: int = 0  #: repairs of the first plan (robots that found no path)
    weights: dict[str, float] = field(default_factory=dict)
    first_plan: str = ""  #: which planner found the first plan (``lacam``, ``prioritized``)
