"""The agents' world simulator: the true context and the seeded motion noise.

It lives on the agent side only. The service never sees the true context: it learns it from
the observations the agents publish when a team stands on a landmark's slots.

A world file is JSON: ``{"true_context": "nominal", "seed": 0, "slip": 0.1, "accuracy":
0.9}`` (``slip`` optional: default the domain's motion model; ``accuracy`` optional: the
sensors' symmetric accuracy, default the mission's, see :meth:`World.read`).

Noisy sensing (issue 15): each robot reads a member of the landmark's observation set drawn
from ``P(omega | c*)`` (:meth:`planner.observation.ObservationModel.sample`), with a random
stream of its own, seeded by the world's seed and the robot id (apart from its motion
stream), so a run is reproducible. The agent reports that raw reading; the service fuses
the team's readings. With an exact model the reading is the paper's noise-free member and
no random number is drawn.

Slips are collision-safe: the agent knows every robot's path of the plan in flight (the
service's :class:`schemas.missions.JointPlan`), and :class:`SlipGuard` lets a robot slip
only onto a cell no other robot is planned on from the next step on and none could slip
onto or stop on during the plan; otherwise the move succeeds as planned. So, in plan time,
no two robots ever share a cell, whatever the others' slips (none of which the agent sees).
"""

from __future__ import annotations

import json
import random
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from planner.domain import Domain
from planner.grid import XY
from schemas.missions import member_name


def sides(u: XY, v: XY) -> tuple[XY, XY]:
    """The two cells beside ``u`` perpendicular to the move ``u -> v`` (where a slip ends)."""
    dx, dy = v[0] - u[0], v[1] - u[1]
    return (u[0] + dy, u[1] + dx), (u[0] - dy, u[1] - dx)


class SlipGuard:
    """Where robot ``me`` may slip during one joint plan without meeting another robot.

    ``paths`` holds every robot's path of the plan (cell per step, one common start). Cell
    ``c`` is safe for ``me``'s move from path index ``k`` to ``k + 1`` when

    * no other robot is planned on ``c`` at any index ``>= k + 1`` (a robot stays on its
      last cell after its path ends), and
    * no other robot could end a slip on ``c``, or stop on ``c`` (a slip with both sides
      blocked, or a stop after its own slip), at any step of the plan.

    The second rule needs no knowledge of the others' actual slips (which ``me`` cannot
    see): two robots never both may slip onto one cell, and a slipped robot, which stops
    where it is until the next plan, is never on a cell another robot will enter.
    """

    def __init__(self, paths: Mapping[str, Sequence[Sequence[int]]], me: str) -> None:
        self.last: dict[XY, float] = {}  #: latest path index another robot is planned on
        self.zone: set[XY] = set()  #: cells another robot could slip onto or stop on
        for r, path in paths.items():
            if r == me or not path:
                continue
            cells = [(int(c[0]), int(c[1])) for c in path]
            for j, c in enumerate(cells):
                self.last[c] = max(self.last.get(c, -1), j)
            self.last[cells[-1]] = float("inf")
            for u, v in zip(cells, cells[1:], strict=False):
                if u != v:
                    self.zone.add(u)
                    self.zone.update(sides(u, v))

    def safe(self, c: XY, k: int) -> bool:
        return c not in self.zone and self.last.get(c, -1) < k + 1

    def at(self, k: int) -> Callable[[XY], bool]:
        return lambda c: self.safe(c, k)


def never(c: XY) -> bool:
    """The guard of a plan whose joint plan is unknown: no slip at all."""
    del c
    return False


@dataclass
class World:
    domain: Domain
    true_context: str
    seed: int = 0
    slip: float | None = None
    #: the sensors' symmetric accuracy; ``None``: the mission's (or the domain's own model)
    accuracy: float | None = None

    def __post_init__(self) -> None:
        self.domain.order_of(self.true_context)  # raises on an unknown context
        if self.slip is None:
            self.slip = self.domain.slip
        if not 0.0 <= self.slip < 1.0:
            raise ValueError(f"slip must be in [0, 1), got {self.slip}")
        if self.accuracy is not None and not 0.0 < self.accuracy <= 1.0:
            raise ValueError(f"accuracy must be in (0, 1], got {self.accuracy}")
        self._sensing: dict[str, random.Random] = {}
        self._models: dict[float | None, Domain] = {None: self.domain}

    @classmethod
    def from_file(cls, domain: Domain, path: str | Path) -> World:
        obj = json.loads(Path(path).read_text())
        acc = obj.get("accuracy")
        return cls(
            domain,
            str(obj["true_context"]),
            int(obj.get("seed", 0)),
            obj.get("slip"),
            None if acc is None else float(acc),
        )

    def rng(self, robot: str) -> random.Random:
        """The robot's own motion-noise stream (deterministic in seed and id)."""
        return random.Random(f"{self.seed}:{robot}")

    def sensing_rng(self, robot: str) -> random.Random:
        """The robot's own sensing-noise stream (deterministic in seed and id; one per
        robot for the world's life, so its k-th reading is fixed by the seed)."""
        rng = self._sensing.get(robot)
        if rng is None:
            rng = self._sensing[robot] = random.Random(f"{self.seed}:{robot}:sense")
        return rng

    def observe(self, landmark: str) -> str:
        """The joint observation at ``landmark`` under the true context (a member name)."""
        i = self.domain.landmark_index(landmark)
        return member_name(self.domain.observation(i, self.true_context))

    def read(self, landmark: str, robot: str, accuracy: float | None = None) -> str:
        """Robot ``robot``'s raw reading at ``landmark`` (a member name).

        The model is the domain's with this world's accuracy if it has one, else with
        ``accuracy`` (the mission's, from the sense request), else the domain's own
        (:meth:`planner.domain.Domain.observation_model`). An exact model gives
        :meth:`observe`, drawing nothing; a noisy one draws from ``P(omega | c*)`` with
        :meth:`sensing_rng`.
        """
        acc = self.accuracy if self.accuracy is not None else accuracy
        dom = self._models.get(acc)
        if dom is None:
            dom = self._models[acc] = self.domain.with_accuracy(acc)
        i = dom.landmark_index(landmark)
        model = dom.observation_model(i)
        if model.noise_free:
            return self.observe(landmark)
        j = model.sample(self.true_context, self.sensing_rng(robot))
        return member_name(model.members[j])

    def move(
        self, u: XY, v: XY, rng: random.Random, safe: Callable[[XY], bool] | None = None
    ) -> XY:
        """Where a move ``u -> v`` ends: ``v``, or with probability ``slip`` beside ``u``.

        The domain's motion model: a slip ends on one of the two cells beside ``u``
        perpendicular to the move (uniformly, if free), else the robot stays at ``u``.
        Waits never slip. ``safe`` (e.g. :meth:`SlipGuard.at`) vetoes cells another robot
        may be on: a slip only ends on a free side cell it accepts, or, with no free side
        cell, at ``u`` if it accepts ``u``; otherwise the move succeeds as planned. ``None``
        means no other robot is around.
        """
        assert self.slip is not None
        if u == v or self.slip <= 0.0 or rng.random() >= self.slip:
            return v
        side = list(sides(u, v))
        rng.shuffle(side)
        ok = safe or (lambda c: True)
        free = [c for c in side if self.domain.grid.in_bounds(c) and self.domain.grid.is_free(c)]
        if free:
            return next((c for c in free if ok(c)), v)
        return u if ok(u) else v
