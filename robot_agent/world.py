"""The agents' world simulator: the true context and the seeded motion noise.

It lives on the agent side only. The service never sees the true context: it learns it from
the observations the agents publish when a team stands on a landmark's slots.

A world file is JSON: ``{"true_context": "nominal", "seed": 0, "slip": 0.1}`` (``slip``
optional: default the domain's motion model).
"""

from __future__ import annotations

import json
import random
from dataclasses import dataclass
from pathlib import Path

from planner.domain import Domain
from planner.grid import XY
from schemas.missions import member_name


@dataclass
class World:
    domain: Domain
    true_context: str
    seed: int = 0
    slip: float | None = None

    def __post_init__(self) -> None:
        self.domain.order_of(self.true_context)  # raises on an unknown context
        if self.slip is None:
            self.slip = self.domain.slip
        if not 0.0 <= self.slip < 1.0:
            raise ValueError(f"slip must be in [0, 1), got {self.slip}")

    @classmethod
    def from_file(cls, domain: Domain, path: str | Path) -> World:
        obj = json.loads(Path(path).read_text())
        return cls(domain, str(obj["true_context"]), int(obj.get("seed", 0)), obj.get("slip"))

    def rng(self, robot: str) -> random.Random:
        """The robot's own motion-noise stream (deterministic in seed and id)."""
        return random.Random(f"{self.seed}:{robot}")

    def observe(self, landmark: str) -> str:
        """The joint observation at ``landmark`` under the true context (a member name)."""
        i = self.domain.landmark_index(landmark)
        return member_name(self.domain.observation(i, self.true_context))

    def move(self, u: XY, v: XY, rng: random.Random) -> XY:
        """Where a move ``u -> v`` ends: ``v``, or with probability ``slip`` beside ``u``.

        The domain's motion model: a slip ends on one of the two cells beside ``u``
        perpendicular to the move (uniformly, if free), else the robot stays at ``u``.
        Waits never slip. (The agent knows only its own cell, so unlike the planner's
        joint simulation it does not avoid the other robots' cells.)
        """
        assert self.slip is not None
        if u == v or self.slip <= 0.0 or rng.random() >= self.slip:
            return v
        dx, dy = v[0] - u[0], v[1] - u[1]
        side = [(u[0] + dy, u[1] + dx), (u[0] - dy, u[1] - dx)]
        rng.shuffle(side)
        for c in side:
            if self.domain.grid.in_bounds(c) and self.domain.grid.is_free(c):
                return c
        return u
