"""Information states, joint moves and plan-to-targets shared by the ARVI and SAIA baselines.

Paper notation -> code
----------------------
Both baselines were published for linear-Gaussian sensing, where the information state
is the robots' state plus the covariance ``Sigma_t`` of the hidden state, and ``Sigma_t``
depends only on *where* the robots sensed, not on what they measured (the Riccati map).
The MR-CUSSP observation function has the same property once the belief is replaced by
its *expected* posterior:

* Hidden state: the true context ``c*``; belief ``b`` over the support ``S``.
* Information state ``I`` (the analogue of ``Sigma_t``): for every context ``c`` in ``S``,
  the posterior support ``I[c] \\subseteq S`` that the observations made so far would leave
  if ``c`` were true (a bitmask over context indices). The root is ``I[c] = S``.
* Observing landmark ``l`` (its ``k`` slots all occupied at one time step):
  ``I'[c] = I[c] \\cap observe(Omega_l, c)`` for every ``c`` -- deterministic, because the
  outcome under every hypothesis is carried along (:meth:`InfoModel.observe`).
* Uncertainty measure (the analogue of ``log det Sigma`` / ``det Sigma``): the expected
  entropy ``H(I) = sum_c b(c) (|I[c]| - 1)`` (:meth:`InfoModel.entropy`), with
  ``H(root) = H(b)`` (:func:`planner.belief.entropy`). A plan's value is the cumulative
  ``J = sum_{t=1..T} H(I_t)``, as in both papers' accumulated-uncertainty objectives.
* Order on information states (the analogue of ``Sigma_A <= Sigma_B``): ``I_A`` *refines*
  ``I_B`` when ``I_A[c] \\subseteq I_B[c]`` for all ``c``; then every future observation
  sequence leaves ``H(I_A') <= H(I_B')``. Its ``epsilon``-relaxation
  (:meth:`InfoModel.disagreement`) is the probability mass of the contexts where
  ``I_A[c]`` is not a subset of ``I_B[c]``.

Landmarks already observed in the run, unplannable ones (``failed``) and those needing
more robots than the team has are left out (:attr:`InfoModel.active`): observing them
again yields the same member, so carrying other hypotheses' outcomes would overstate them.

Example
-------
>>> from planner.builtin import load_builtin
>>> d = load_builtin("salp-hardware")
>>> m = InfoModel.of(d, d.prior, frozenset(), 5)
>>> m.entropy(m.root())
2.0
>>> cave, crevice = d.landmark_index("cave"), d.landmark_index("crevice")
>>> round(m.entropy(m.observe(m.root(), cave)), 3)  # strong-current | the other two
0.667
>>> m.entropy(m.step(m.root(), [cave, crevice]))  # both together separate all three
0.0

Noisy landmarks (:mod:`planner.observation`): a posterior never reaches 0 under noise, so
the support above would never shrink and a baseline would read the same landmark for ever.
Both baselines therefore plan on the *effective* support, the contexts whose posterior is
at least :data:`NOISY_SUPPORT_FLOOR`, on the landmarks' exact members; the executor reads
noisy landmarks noisily and decides at ``1 - delta``. Once repeated readings push the
contexts a landmark separates below the floor, that landmark stops being informative and
the baseline moves on. With every landmark noise-free the floor is 0: the paper's model.

A plan whose first observation needs nobody to move (the team already stands on the
landmark: every round's information state starts afresh, so a re-read is credited) would
be "no targets" to :func:`to_targets`, and the run would stop undecided. Under noise it is
a re-read: :func:`hold_to_reread` holds the robots and reads those landmarks again, when
their expected information gain (:func:`planner.observation.expected_information_gain`,
the model CIMOP ranks by) under the current belief is positive. Noise-free, such a
landmark was observed and is skipped, so this never happens: the paper's runs are unchanged.
"""

from __future__ import annotations

import random
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

from planner.belief import Belief, observe
from planner.cimop import EPS, DistanceCache
from planner.domain import Domain
from planner.grid import XY, Grid
from planner.inference import Targets
from planner.observation import expected_information_gain
from planner.result import StopReason

Info = tuple[int, ...]  #: per context index: bitmask of the posterior support (0: b(c) = 0)

#: noisy landmarks: contexts below this posterior count as ruled out when planning
NOISY_SUPPORT_FLOOR = 1e-3


@dataclass(frozen=True)
class InfoModel:
    """The planning model of one round: belief, landmark observation masks, slot cells."""

    probs: tuple[float, ...]
    support: int  #: bitmask of the contexts with b(c) > 0
    masks: tuple[tuple[int, ...], ...]  #: per landmark, per context: mask of observe(Omega, c)
    slots: tuple[tuple[int, ...], ...]  #: per landmark: slot cell indices
    active: tuple[int, ...]  #: landmarks that can still change an information state
    by_slot: Mapping[int, tuple[int, ...]]  #: slot cell -> active landmarks using it

    @classmethod
    def of(cls, domain: Domain, belief: Belief, skip: Iterable[int], robots: int) -> InfoModel:
        """The model for ``belief``; ``skip``: observed or unplannable landmarks."""
        names = domain.context_names
        bit = {c: 1 << j for j, c in enumerate(names)}
        floor = NOISY_SUPPORT_FLOOR if domain.noisy else 0.0
        support = sum(bit[c] for c, p in zip(names, belief.probs, strict=True) if p > floor) or sum(
            bit[c] for c in belief.support
        )
        skipped = set(skip)
        masks: list[tuple[int, ...]] = []
        active: list[int] = []
        for i, lm in enumerate(domain.landmarks):
            row = tuple(
                sum(bit[x] for x in observe(lm.observations, c)) & support
                if bit[c] & support
                else 0
                for c in names
            )
            masks.append(row)
            splits = any(row[j] != support for j in range(len(names)) if row[j])
            if i not in skipped and lm.team_size <= robots and splits:
                active.append(i)
        slots = tuple(tuple(domain.grid.cell(s) for s in lm.slots) for lm in domain.landmarks)
        by_slot: dict[int, list[int]] = {}
        for i in active:
            for s in slots[i]:
                by_slot.setdefault(s, []).append(i)
        return cls(
            probs=belief.probs,
            support=support,
            masks=tuple(masks),
            slots=slots,
            active=tuple(active),
            by_slot={s: tuple(v) for s, v in by_slot.items()},
        )

    def root(self) -> Info:
        return tuple(self.support if p > 0.0 else 0 for p in self.probs)

    def observe(self, info: Info, landmark: int) -> Info:
        m = self.masks[landmark]
        return tuple(a & b for a, b in zip(info, m, strict=True))

    def entropy(self, info: Info) -> float:
        """Expected entropy ``sum_c b(c) (|I[c]| - 1)``."""
        return float(
            sum(p * (a.bit_count() - 1) for p, a in zip(self.probs, info, strict=True) if a)
        )

    def reduction(self, info: Info, landmark: int) -> float:
        """Expected entropy reduction of observing ``landmark`` from ``info``."""
        return self.entropy(info) - self.entropy(self.observe(info, landmark))

    def disagreement(self, a: Info, b: Info) -> float:
        """Probability mass of the contexts where ``a[c]`` is not within ``b[c]`` (0: refines)."""
        return float(sum(p for p, x, y in zip(self.probs, a, b, strict=True) if x & ~y))

    def completed(self, occupied: frozenset[int] | set[int]) -> tuple[int, ...]:
        """Active landmarks whose slots are all in ``occupied`` (cell indices)."""
        seen: set[int] = set()
        out: list[int] = []
        for c in occupied:
            for i in self.by_slot.get(c, ()):
                if i not in seen:
                    seen.add(i)
                    if all(s in occupied for s in self.slots[i]):
                        out.append(i)
        out.sort()
        return tuple(out)

    def step(self, info: Info, landmarks: Iterable[int]) -> Info:
        for i in landmarks:
            info = self.observe(info, i)
        return info


@dataclass(frozen=True)
class PlanStats:
    """How one planning round of a baseline ended (every search reports why it stopped)."""

    reason: StopReason  #: ``solved``: the configured search finished; else the budget hit
    expansions: int  #: nodes expanded (ARVI) or tree nodes added (SAIA)
    seconds: float
    iterations: int  #: ARVI: completed anytime passes; SAIA: samples drawn
    value: float  #: the executed plan's cumulative expected entropy ``J``
    entropy: float  #: its expected entropy at the end of the plan


def moves(grid: Grid, cell: int) -> tuple[int, ...]:
    """Wait first, then the 4-neighbours: the motion primitives of one robot."""
    return (cell, *grid.neighbors[cell])


def repair(current: Sequence[int], intended: Sequence[int]) -> tuple[int, ...]:
    """``intended`` with conflicting robots made to wait until no vertex or swap conflict is left.

    >>> repair((0, 1), (1, 0))  # a swap: both wait
    (0, 1)
    >>> repair((0, 2), (1, 1))  # the same cell: the higher index waits
    (1, 2)
    """
    nxt = list(intended)
    n = len(nxt)
    while True:
        bad: set[int] = set()
        where: dict[int, int] = {}
        for r in range(n):
            o = where.get(nxt[r])
            if o is None:
                where[nxt[r]] = r
            else:  # the mover yields to a robot that waits there, else the higher index yields
                bad.add(o if nxt[o] != current[o] and nxt[r] == current[r] else r)
        for r in range(n):
            o = where.get(current[r])
            if o is not None and o != r and nxt[r] == current[o] and nxt[r] != current[r]:
                bad.update((r, o))
        bad = {r for r in bad if nxt[r] != current[r]}
        if not bad:
            return tuple(nxt)
        for r in bad:
            nxt[r] = current[r]


def step_toward(grid: Grid, cache: DistanceCache, cell: int, goal: int, rng: random.Random) -> int:
    """A neighbour (or ``cell``) on a shortest path to ``goal``, ties broken by ``rng``."""
    dmap = cache.to(grid.xy(goal))
    d = dmap[cell]
    if d <= 0:
        return cell
    best = [nb for nb in grid.neighbors[cell] if 0 <= dmap[nb] < d]
    return rng.choice(best) if best else cell


def first_gain(
    model: InfoModel, joint: Sequence[Sequence[int]]
) -> tuple[int, tuple[int, ...]] | None:
    """First time ``t >= 1`` at which ``joint`` (per robot, cells per step) observes something new.

    Returns ``(t, landmarks observed at t that changed the information state)``.
    """
    info = model.root()
    horizon = max((len(p) for p in joint), default=0)
    for t in range(1, horizon):
        occ = frozenset(p[min(t, len(p) - 1)] for p in joint)
        gained = []
        for i in model.completed(occ):
            nxt = model.observe(info, i)
            if nxt != info:
                gained.append(i)
                info = nxt
        if gained:
            return t, tuple(gained)
    return None


def joint_value(model: InfoModel, joint: Sequence[Sequence[int]]) -> tuple[float, float]:
    """``(J, H_T)`` of a joint plan under the real observation function (robots park at ends)."""
    info = model.root()
    horizon = max((len(p) for p in joint), default=0)
    total = 0.0
    for t in range(1, horizon):
        occ = frozenset(p[min(t, len(p) - 1)] for p in joint)
        info = model.step(info, model.completed(occ))
        total += model.entropy(info)
    return total, model.entropy(info)


def to_targets(
    grid: Grid, joint: Sequence[Sequence[int]], t: int, landmarks: Sequence[int]
) -> Targets | None:
    """Receding horizon: every robot's cell at step ``t`` of ``joint`` (``None``: nobody moves)."""
    cells = {r: grid.xy(p[min(t, len(p) - 1)]) for r, p in enumerate(joint)}
    if all(cells[r] == grid.xy(p[0]) for r, p in enumerate(joint)):
        return None
    return Targets(cells, tuple(landmarks))


def hold_to_reread(
    domain: Domain,
    belief: Belief,
    joint: Sequence[Sequence[int]],
    landmarks: Sequence[int],
) -> Targets | None:
    """Noisy landmarks: every robot holds and ``landmarks`` (already occupied) are read again.

    Keeps the landmarks whose re-read has positive expected information gain under
    ``belief`` and their :meth:`planner.domain.Domain.observation_model`; ``None`` when none
    has; a noise-free landmark is never read again (it would give the same member).

    >>> from planner.builtin import load_builtin
    >>> d = load_builtin("salp-hardware")
    >>> cave = d.landmark_index("cave")
    >>> hold_to_reread(d, d.prior, [[0]], [cave]) is None  # noise-free: never a re-read
    True
    >>> n = d.with_accuracy(0.8)
    >>> hold_to_reread(n, n.prior, [[0]], [cave]).landmarks == (cave,)
    True
    """
    if not domain.noisy:
        return None
    keep = tuple(
        i
        for i in landmarks
        if not (m := domain.observation_model(i)).noise_free  # exact: the same member again
        and expected_information_gain(belief, m) > EPS
    )
    if not keep:
        return None
    return Targets({r: domain.grid.xy(p[0]) for r, p in enumerate(joint)}, keep)


def cells_of(grid: Grid, positions: Sequence[XY]) -> tuple[int, ...]:
    return tuple(grid.cell(p) for p in positions)
