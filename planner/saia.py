"""SAIA baseline, adapted to joint observations: sampled, independent information gathering.

Paper notation -> code
----------------------
* SAIA samples observation actions instead of optimising them: here each robot
  independently samples a landmark with probability proportional to its expected entropy
  reduction under the current belief (:func:`planner.belief.entropy_reduction`), then
  goes to that landmark's nearest slot not claimed by an earlier robot of this round
  (up to ``RESAMPLES`` draws; a robot that finds no free slot holds its cell).
* No teams are formed: a joint observation happens only when the samples of enough robots
  land on the same landmark and they fill its ``k`` slots at the same time step.

Guarantee
---------
Never infers a wrong context; may fail to collapse (status ``undetermined`` at the
round/step limits). Deterministic given the seed of the run (the sampler is the
``random.Random`` passed in by :func:`planner.executor.run_inference`).
"""

from __future__ import annotations

import random

from planner.belief import entropy_reduction
from planner.cimop import EPS, DistanceCache
from planner.domain import Domain
from planner.executor import InferenceState, Targets
from planner.grid import XY

RESAMPLES = 4


class SaiaPolicy:
    name = "saia"

    def __init__(self, domain: Domain, robots: int) -> None:
        self.domain = domain
        self.robots = robots
        self.cache = DistanceCache(domain.grid)

    def targets(self, state: InferenceState, rng: random.Random) -> Targets | None:
        lms = self.domain.landmarks
        idx: list[int] = []
        weights: list[float] = []
        for i, lm in enumerate(lms):
            if i in state.failed or i in state.observed:
                continue
            red = entropy_reduction(state.belief, lm.observations)
            if red > EPS:
                idx.append(i)
                weights.append(red)
        if not idx:
            return None
        claimed: set[XY] = set()
        cells: dict[int, XY] = {}
        used: list[int] = []
        for r, pos in enumerate(state.positions):
            for _ in range(RESAMPLES):
                i = rng.choices(idx, weights=weights)[0]
                free = [
                    s for s in lms[i].slots if s not in claimed and self.cache.dist(pos, s) < 10**9
                ]
                if not free:
                    continue
                s = min(free, key=lambda c: (self.cache.dist(pos, c), c))
                claimed.add(s)
                cells[r] = s
                if i not in used:
                    used.append(i)
                break
        if not cells:
            return None
        return Targets(cells, tuple(used))
