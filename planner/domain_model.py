"""The MR-CUSSP problem model: a validated domain (grid, objectives, contexts, landmarks,
robots, motion). :mod:`planner.domain` reads and writes it as the JSON domain format and
re-exports every name here (``from planner.domain import Domain`` stays the way in).

Paper notation -> code
----------------------
* Grid world and objectives ``o_1..o_n`` (cost layers): :attr:`Domain.grid`,
  :attr:`Domain.costs` (a :class:`planner.costs.CostModel`).
* Contexts ``C`` and their lexicographic orders ``Theta(c)``: :class:`Context`
  (``order`` = objective names, highest priority first), :meth:`Domain.order_of`.
* Initial belief ``b_0``: :attr:`Domain.prior` (from the contexts' ``prior`` weights,
  uniform by default).
* Landmarks ``L``: :class:`Landmark` with its cell, its required team size ``k``
  (:attr:`Landmark.team_size` = number of slots), its configuration (chain, ring, star,
  pair) given by explicit slot cells, and its observation set ``Omega_l`` (a partition or
  cover of the contexts; see :mod:`planner.belief` for the observation function).
* Robots: starts and (stage-2) goals, in ``(x, y)``; :meth:`Domain.robots` takes the
  first ``n``.
* Motion model: :attr:`Domain.slip`, probability that a *move* ends on another neighbour
  of the robot's cell (0 = deterministic); planning uses the most-likely outcome.

The true context is not part of a domain: it is a parameter of a run.
With a ``fire`` (:mod:`planner.fire`), :attr:`Domain.costs` are the base layers
(:attr:`Domain.base_costs`) plus the fire at :attr:`Domain.fire_step` (:meth:`Domain.at_step`).

Guarantee
---------
A :class:`Domain` that exists is valid: ``__post_init__`` checks every context order,
the prior, every landmark (free distinct slots, its configuration's shape, an
observation set covering the contexts, a noise model of its members), the robots' cells
and the slip, and raises :class:`planner.errors.InvalidProblem` naming the entry.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from enum import Enum

from planner.belief import Belief, Member
from planner.belief import observe as _observe
from planner.costs import CostModel, LexOrder
from planner.errors import InvalidProblem
from planner.fire import Fire
from planner.grid import XY, Grid
from planner.observation import ObservationModel
from planner.problem import check_cells


class Configuration(str, Enum):
    """Shape the team must take on a landmark's slots."""

    CHAIN = "chain"  #: slots form a 4-connected path, in order
    RING = "ring"  #: slots form a 4-connected cycle, in order (at least 4)
    STAR = "star"  #: first slot is the centre, every other slot is adjacent to it
    PAIR = "pair"  #: exactly two slots, anywhere (paired checkpoints)


@dataclass(frozen=True)
class Context:
    name: str
    order: tuple[str, ...]  #: objective names, highest priority first
    prior: float = 1.0  #: unnormalised weight of ``b_0``


@dataclass(frozen=True)
class Landmark:
    """A landmark: where a team of ``team_size`` robots observes jointly."""

    name: str
    cell: XY
    configuration: Configuration
    slots: tuple[XY, ...]  #: absolute cells ``(x, y)``
    observations: tuple[Member, ...]
    #: ``P(omega | c)`` of a noisy landmark (:mod:`planner.observation`); ``None``: the
    #: paper's exact observation function
    noise: ObservationModel | None = None

    @property
    def team_size(self) -> int:
        return len(self.slots)

    def offsets(self) -> tuple[XY, ...]:
        x0, y0 = self.cell
        return tuple((x - x0, y - y0) for x, y in self.slots)


@dataclass(frozen=True, eq=False)
class Domain:
    """A validated MR-CUSSP problem (see the module docstring)."""

    name: str
    grid: Grid
    costs: CostModel
    contexts: tuple[Context, ...]
    landmarks: tuple[Landmark, ...]
    starts: tuple[XY, ...]
    goals: tuple[XY, ...]
    slip: float = 0.0
    description: str = ""
    fire: Fire | None = None  #: fire and wind spots (forest fire); ``costs`` include them
    fire_step: int = 0  #: the step of the fire that ``costs`` show
    base_costs: CostModel | None = None  #: the layers without the fire (``None``: ``costs``)
    _orders: dict[str, LexOrder] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.costs.grid is not self.grid:
            raise InvalidProblem("the cost model was built for another grid")
        if not self.contexts:
            raise InvalidProblem("a domain needs at least one context")
        names = [c.name for c in self.contexts]
        if len(set(names)) != len(names):
            raise InvalidProblem(f"context names must be unique, got {names}")
        orders: dict[str, LexOrder] = {}
        for c in self.contexts:
            if sorted(c.order) != sorted(self.costs.names) or len(set(c.order)) != len(c.order):
                raise InvalidProblem(
                    f"context {c.name!r}: order {list(c.order)} must list each objective"
                    f" {list(self.costs.names)} exactly once"
                )
            if not (c.prior >= 0.0) or c.prior == float("inf"):
                raise InvalidProblem(f"context {c.name!r}: prior must be a finite number >= 0")
            orders[c.name] = self.costs.order_by_names(c.order)
        if not sum(c.prior for c in self.contexts) > 0:
            raise InvalidProblem("the prior gives every context probability 0")
        object.__setattr__(self, "_orders", orders)
        seen_lm: set[str] = set()
        for lm in self.landmarks:
            if lm.name in seen_lm:
                raise InvalidProblem(f"landmark name {lm.name!r} is used twice")
            seen_lm.add(lm.name)
            _check_landmark(self.grid, lm, set(names))
        starts = tuple((int(x), int(y)) for x, y in self.starts)
        goals = tuple((int(x), int(y)) for x, y in self.goals)
        if len(starts) != len(goals):
            raise InvalidProblem(f"{len(starts)} robot starts but {len(goals)} goals")
        check_cells(self.grid, starts, "start")
        check_cells(self.grid, goals, "goal")
        object.__setattr__(self, "starts", starts)
        object.__setattr__(self, "goals", goals)
        if not (0.0 <= self.slip < 1.0):
            raise InvalidProblem(f"slip must be in [0, 1), got {self.slip}")
        if self.fire is not None:
            base = self.base_costs
            if base is None or base.grid is not self.grid or base.names != self.costs.names:
                raise InvalidProblem("a domain with a fire needs its base_costs on its grid")
            self.fire.check(self.grid, self.costs.names)

    def at_step(self, step: int) -> Domain:
        """This domain with the cost layers of the fire at ``step`` (itself without fire).

        Stage 2 plans on ``at_step(t)`` for the step ``t`` it starts at.
        """
        if self.fire is None or step == self.fire_step:
            return self
        assert self.base_costs is not None
        return dataclasses.replace(
            self, costs=self.fire.apply(self.base_costs, step), fire_step=step
        )

    # -- queries --------------------------------------------------------------------------
    @property
    def context_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.contexts)

    @property
    def prior(self) -> Belief:
        return Belief(self.context_names, tuple(c.prior for c in self.contexts))

    @property
    def max_robots(self) -> int:
        return len(self.starts)

    def order_of(self, context: str) -> LexOrder:
        try:
            return self._orders[context]
        except KeyError:
            raise InvalidProblem(
                f"unknown context {context!r}; {self.name} has {list(self.context_names)}"
            ) from None

    def order_names(self, context: str) -> tuple[str, ...]:
        names = self.costs.names
        return tuple(names[i] for i in self.order_of(context).ranks)

    def robots(self, n: int | None = None) -> tuple[tuple[XY, ...], tuple[XY, ...]]:
        """Starts and goals of the first ``n`` robots (all when ``None``)."""
        if n is None:
            n = self.max_robots
        if not 1 <= n <= self.max_robots:
            raise InvalidProblem(
                f"{self.name} defines {self.max_robots} robots; asked for {n}"
                f" (must be 1..{self.max_robots})"
            )
        return self.starts[:n], self.goals[:n]

    def observation(self, landmark: int, true_context: str) -> Member:
        """The joint observation at ``landmark`` under ``true_context``."""
        self.order_of(true_context)
        return _observe(self.landmarks[landmark].observations, true_context)

    def observation_model(self, landmark: int) -> ObservationModel:
        """``P(omega | c)`` at ``landmark``: its noise model, or the paper's exact one."""
        lm = self.landmarks[landmark]
        if lm.noise is not None:
            return lm.noise
        return ObservationModel.exact(lm.name, lm.observations, self.context_names)

    @property
    def noisy(self) -> bool:
        """Some landmark's readings can be wrong (stage 1 then decides at ``1 - delta``)."""
        return any(lm.noise is not None and not lm.noise.noise_free for lm in self.landmarks)

    def with_accuracy(self, accuracy: float | None) -> Domain:
        """Every landmark read with symmetric ``accuracy`` (``None``: this domain as is).

        A landmark with a single observation member says nothing and cannot be misread:
        it keeps the exact model.
        """
        if accuracy is None:
            return self
        lms = tuple(
            lm
            if len(lm.observations) < 2
            else dataclasses.replace(
                lm,
                noise=ObservationModel.symmetric(
                    lm.name, lm.observations, self.context_names, accuracy
                ),
            )
            for lm in self.landmarks
        )
        return dataclasses.replace(self, landmarks=lms)

    def landmark_index(self, name: str) -> int:
        for i, lm in enumerate(self.landmarks):
            if lm.name == name:
                return i
        raise InvalidProblem(f"unknown landmark {name!r}")

    def slot_cells(self) -> frozenset[XY]:
        return frozenset(s for lm in self.landmarks for s in lm.slots)


# -- validation helpers -------------------------------------------------------------------
def _adjacent(a: XY, b: XY) -> bool:
    return abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1


def _check_landmark(grid: Grid, lm: Landmark, contexts: set[str]) -> None:
    where = f"landmark {lm.name!r}"
    if not grid.in_bounds(lm.cell) or not grid.is_free(lm.cell):
        raise InvalidProblem(f"{where}: cell (x={lm.cell[0]}, y={lm.cell[1]}) is not a free cell")
    if not lm.slots:
        raise InvalidProblem(f"{where}: needs at least one slot")
    if lm.noise is not None and (
        set(lm.noise.contexts) != contexts or lm.noise.members != lm.observations
    ):
        raise InvalidProblem(f"{where}: its noise model is for other contexts or members")
    if len(set(lm.slots)) != len(lm.slots):
        raise InvalidProblem(f"{where}: slots must be distinct cells")
    for s in lm.slots:
        if not grid.in_bounds(s):
            raise InvalidProblem(f"{where}: slot (x={s[0]}, y={s[1]}) is outside the map")
        if not grid.is_free(s):
            raise InvalidProblem(f"{where}: slot (x={s[0]}, y={s[1]}) is on an obstacle")
    sl = lm.slots
    cfg = lm.configuration
    if cfg is Configuration.PAIR and len(sl) != 2:
        raise InvalidProblem(f"{where}: a pair has exactly 2 slots, got {len(sl)}")
    if cfg is Configuration.CHAIN:
        if len(sl) < 2 or not all(_adjacent(a, b) for a, b in zip(sl, sl[1:], strict=False)):
            raise InvalidProblem(f"{where}: chain slots must be >= 2 cells, each next to the last")
    if cfg is Configuration.RING:
        ok = len(sl) >= 4 and all(_adjacent(sl[i], sl[(i + 1) % len(sl)]) for i in range(len(sl)))
        if not ok:
            raise InvalidProblem(f"{where}: ring slots must be >= 4 cells forming a closed cycle")
    if cfg is Configuration.STAR:
        if len(sl) < 3 or not all(_adjacent(sl[0], s) for s in sl[1:]):
            raise InvalidProblem(
                f"{where}: star slots must be a centre and >= 2 cells adjacent to it"
            )
    if not lm.observations:
        raise InvalidProblem(f"{where}: empty observation set")
    covered: set[str] = set()
    for m in lm.observations:
        if not m:
            raise InvalidProblem(f"{where}: an observation member is empty")
        unknown = set(m) - contexts
        if unknown:
            raise InvalidProblem(f"{where}: observation names unknown contexts {sorted(unknown)}")
        covered |= m
    if covered != contexts:
        raise InvalidProblem(
            f"{where}: observation set does not cover contexts {sorted(contexts - covered)}"
        )
