"""ARVI baseline, adapted to joint observations: per-robot value of information.

Paper notation -> code
----------------------
* ARVI chooses, for each robot *independently*, the observation action of highest value
  of information per unit of travel. Here the value of landmark ``l`` under belief ``b``
  is its expected entropy reduction (:func:`planner.belief.entropy_reduction`), discounted
  by ``1 + attempts(l)`` (the rounds that already sent robots to it), and robot ``i``
  picks ``argmax_l value(l) / (1 + d(i, l))`` where ``d`` is the true path distance to
  ``l``'s nearest slot not yet claimed by an earlier robot of this round. The robot then
  goes to that slot.
* Robots do not form teams and do not wait for each other: a joint observation happens
  only when, by chance, robots fill all ``k`` slots of one landmark at the same time step.

Guarantee
---------
Like every stage-1 policy here it never infers a wrong context (observations contain the
true context). It may fail to collapse the belief; the run then stops at the round/step
limits with status ``undetermined``. Deterministic.
"""

from __future__ import annotations

import random

from planner.belief import entropy_reduction
from planner.cimop import EPS, DistanceCache
from planner.domain import Domain
from planner.executor import InferenceState, Targets
from planner.grid import XY


class ArviPolicy:
    name = "arvi"

    def __init__(self, domain: Domain, robots: int) -> None:
        self.domain = domain
        self.robots = robots
        self.cache = DistanceCache(domain.grid)

    def targets(self, state: InferenceState, rng: random.Random) -> Targets | None:
        del rng
        lms = self.domain.landmarks
        value = {}
        for i, lm in enumerate(lms):
            if i in state.failed or i in state.observed:
                continue
            red = entropy_reduction(state.belief, lm.observations)
            if red > EPS:
                value[i] = red / (1 + state.attempts[i])
        if not value:
            return None
        claimed: set[XY] = set()
        cells: dict[int, XY] = {}
        used: list[int] = []
        for r, pos in enumerate(state.positions):
            best: tuple[float, int, XY] | None = None
            for i, v in value.items():
                free = [s for s in lms[i].slots if s not in claimed]
                if not free:
                    continue
                s = min(free, key=lambda c: (self.cache.dist(pos, c), c))
                d = self.cache.dist(pos, s)
                if d >= 10**9:
                    continue
                score = v / (1 + d)
                if best is None or score > best[0] + EPS:
                    best = (score, i, s)
            if best is None:
                continue
            _, i, s = best
            claimed.add(s)
            cells[r] = s
            if i not in used:
                used.append(i)
        if not cells:
            return None
        return Targets(cells, tuple(used))
