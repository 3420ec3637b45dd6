"""ARVI: anytime reduced value iteration with coordinate descent (Schlotfeldt et al., RA-L 2018).

Paper notation -> code
----------------------
The published planner, for robots with states ``x_i`` sensing a Gaussian hidden state:

* Each robot ``i`` in turn (coordinate descent, "decentralized") plans an open-loop
  control sequence ``sigma_i`` of horizon ``T`` that minimises the accumulated uncertainty
  of the hidden state *given the sequences* ``sigma_1..sigma_{i-1}`` *fixed before it*;
  the result is within a factor 1/2 of the joint optimum for submodular objectives.
* Robot ``i``'s search is reduced value iteration (RVI, Atanasov et al., ICRA 2014): a
  forward search over information states ``(x_t, Sigma_t)``, layer by layer up to ``T``,
  where after each layer the nodes that are ``(epsilon, delta)``-redundant are pruned: a
  node whose robot state is within ``delta`` of a kept node's and whose covariance is
  within ``epsilon`` of being dominated by it. ``epsilon = delta = 0`` keeps every
  non-dominated node, so the search is exact.
* Anytime: the search runs first with coarse ``(epsilon, delta)`` (fast, suboptimal), then
  again with finer ones while time remains, keeping the best plan found.

The adaptation to MR-CUSSP (:mod:`planner.stage1_info` maps ``Sigma_t`` to the
information state ``I_t``):

* ``x_t``: robot ``i``'s grid cell; controls: wait or one of 4 moves; ``T``:
  :attr:`ArviConfig.horizon`. Robot ``i`` avoids the cells the robots planned before it
  occupy at each step (vertex and swap conflicts) and the cells of the robots not yet
  planned (they hold until planned), so the fixed plans stay collision-free; in a
  one-cell corridor a robot therefore cannot pass one that plans after it.
* Node ``(x_t, I_t, g_t, m_t)``: ``g_t = sum_{s<=t} H(I_s)`` (the objective so far), ``m_t``
  the moves made (second key: among equally informative plans the robot moves least).
* Pruning (:meth:`_Layer.add`): node ``B`` is redundant w.r.t. a kept node ``A`` when
  ``|x_A - x_B|_1 <= delta``, ``g_A <= g_B + epsilon``, ``m_A <= m_B`` and ``I_A``
  ``epsilon``-refines ``I_B`` (the contexts ``c`` with ``I_A[c]`` not within ``I_B[c]``
  have probability at most ``epsilon``). Nodes are added best first, by ``(H, g, m)``.
  At ``epsilon = delta = 0`` this is exact dominance (same cell, refinement, no more
  cost): the per-robot search then returns the optimum of ``(J, moves)`` over all its
  move sequences (tested against exhaustive enumeration). Default passes:
  ``epsilon = 0.25`` then ``0``, both with ``delta = 0``: on a grid, ``delta >= 1`` lets
  the node that waited prune every neighbour that moved (same information, fewer moves),
  so the robots never leave; ``delta`` stays available (:attr:`ArviConfig.deltas`).
* Coordinate descent is one sweep, as published (:attr:`ArviConfig.sweeps` adds sweeps
  that replan each robot given all others, kept only when the joint value improves). It
  is not jointly optimal in general (a tested 2-robot instance stops at ``J = 4`` where
  the optimum is ``10/3``).
* **Changed: joint observations.** In this model a landmark observes only when all its
  ``k`` slots are occupied at one time step, so robot 1 alone (and any robot while fewer
  than ``k`` are committed) gains nothing and coordinate descent would stall with
  everyone holding. The value of robot ``i``'s plan therefore also counts, at step ``t``,
  a landmark the committed robots and robot ``i`` *partly* occupy as observed when the
  robots not yet planned (``W`` of them) can fill its missing slots: missing slots are
  credited in order of (fewest missing, landmark index) while their total is at most
  ``W`` and each missing slot is within ``t`` steps of some unplanned robot
  (:meth:`Committed.credited`). This is an optimistic bound on the robots still to plan; it
  depends only on the cells at ``t``, so pruning stays exact. With ``k = 1`` landmarks no
  landmark would ever be partly occupied and the rule would vanish, leaving the published
  algorithm (the domain format has ``k >= 2``, so here it is always in play). The last
  robot (``W = 0``) plans under the real observation function.
* Receding horizon, as the executor replans after every belief change: the joint plan's
  real value is evaluated (:func:`planner.stage1_info.joint_value`); the robots are sent
  to their cells at the first step where it observes something new (else at ``T``).
  **Changed:** when no robot would move (every informative slot is farther than ``T``)
  the round is planned again with ``2T``, up to :attr:`ArviConfig.max_horizon`; the
  paper fixes ``T``. Noisy landmarks: a plan whose first observation needs nobody to move
  is a re-read of the landmark the team stands on, held and read again
  (:func:`planner.stage1_info.hold_to_reread`) instead of "no targets" at every horizon.
* Budget (:attr:`ArviConfig.seconds`, :attr:`ArviConfig.max_expansions`, per round): a
  pass stopped by it returns what it has (robots not yet planned hold) if no earlier pass
  finished. :attr:`ArviPolicy.log` records, per round, why it stopped
  (:class:`planner.stage1_info.PlanStats`).

Guarantee
---------
Never infers a wrong context (only real observations update the belief, in the
executor). With ``epsilon = delta = 0`` each robot's plan is optimal given those fixed
before it and the optimistic credit. It may fail to collapse: the run then stops with
status ``undetermined`` (no informative plan within the horizon, or the round/step
limits). A round whose budget stopped the first pass before any robot moved returns no
targets, which the executor also reports as ``undetermined``: :attr:`ArviPolicy.log`
then says ``deadline`` or ``expansions``. Deterministic (no randomness is drawn).
"""

from __future__ import annotations

import random
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

from planner.budget import Budget, BudgetExceeded
from planner.cimop import DistanceCache
from planner.domain import Domain
from planner.errors import InvalidProblem
from planner.grid import Grid
from planner.inference import InferenceState, Targets
from planner.result import StopReason
from planner.stage1_info import (
    Info,
    InfoModel,
    PlanStats,
    cells_of,
    first_gain,
    hold_to_reread,
    joint_value,
    moves,
    to_targets,
)


@dataclass(frozen=True)
class ArviConfig:
    """Parameters of ARVI (see the module docstring)."""

    horizon: int = 24  #: T, steps per robot plan
    epsilons: tuple[float, ...] = (0.25, 0.0)  #: epsilon of each anytime pass
    deltas: tuple[int, ...] = (0, 0)  #: delta (cells, L1) of each anytime pass
    seconds: float = 60.0  #: deadline of one planning round
    max_expansions: int = 5_000_000  #: node expansions of one planning round
    optimistic: bool = True  #: credit landmarks the robots not yet planned can complete
    sweeps: int = 1  #: coordinate-descent sweeps (the published planner: 1)
    max_horizon: int = 96  #: T is doubled up to this while no plan moves anyone

    def __post_init__(self) -> None:
        if self.horizon < 1 or self.sweeps < 1 or self.max_horizon < self.horizon:
            raise InvalidProblem("ARVI needs horizon >= 1, sweeps >= 1, max_horizon >= horizon")
        if not self.epsilons or len(self.epsilons) != len(self.deltas):
            raise InvalidProblem("ARVI needs one delta per epsilon, and at least one pass")
        if any(e < 0 for e in self.epsilons) or any(d < 0 for d in self.deltas):
            raise InvalidProblem("ARVI epsilon and delta must be >= 0")


@dataclass
class _Node:
    cell: int
    info: Info
    g: float  #: sum of H(I_s), s = 1..t
    m: int  #: moves made
    h: float  #: H(I_t)
    parent: _Node | None


@dataclass
class _Layer:
    """The kept nodes of one time step, by cell."""

    eps: float
    delta: int
    grid: Grid
    model: InfoModel
    kept: dict[int, list[_Node]] = field(default_factory=dict)

    def add(self, b: _Node) -> None:
        """Keep ``b`` unless it is (epsilon, delta)-redundant w.r.t. a kept node."""
        for c in self._near(b.cell):
            for a in self.kept.get(c, ()):
                if (
                    a.g <= b.g + self.eps
                    and a.m <= b.m
                    and (a.info == b.info or self.model.disagreement(a.info, b.info) <= self.eps)
                ):
                    return
        self.kept.setdefault(b.cell, []).append(b)

    def _near(self, cell: int) -> list[int]:
        if self.delta == 0:
            return [cell]
        w = self.grid.width
        y0, x0 = divmod(cell, w)
        out = []
        for dy in range(-self.delta, self.delta + 1):
            r = self.delta - abs(dy)
            for dx in range(-r, r + 1):
                x, y = x0 + dx, y0 + dy
                if 0 <= x < w and 0 <= y < self.grid.height:
                    out.append(y * w + x)
        return out

    def nodes(self) -> list[_Node]:
        return [n for c in sorted(self.kept) for n in self.kept[c]]


@dataclass
class Committed:
    """The plans fixed before robot ``i`` and what the robots not yet planned may add."""

    model: InfoModel
    cache: DistanceCache
    grid: Grid
    horizon: int
    fixed: list[list[int]]  #: cells per step 0..T of each committed robot
    waiting: list[int]  #: cells of the robots not yet planned
    optimistic: bool
    _memo: dict[tuple[int, int], tuple[int, ...]] = field(default_factory=dict)
    _reach_memo: dict[int, int] = field(default_factory=dict)

    def occupied(self, t: int) -> set[int]:
        return {p[t] for p in self.fixed}

    def credited(self, t: int, cell: int) -> tuple[int, ...]:
        """Landmarks observed at step ``t`` with robot ``i`` on ``cell``."""
        key = (t, cell if cell in self.model.by_slot else -1)  # off-slot cells change nothing
        got = self._memo.get(key)
        if got is not None:
            return got
        occ = self.occupied(t)
        if key[1] >= 0:
            occ.add(cell)
        real = self.model.completed(occ)
        out = list(real)
        budget = len(self.waiting) if self.optimistic else 0
        if budget:
            partial = []
            for i in self.model.active:
                if i in real:
                    continue
                miss = [s for s in self.model.slots[i] if s not in occ]
                if len(miss) < len(self.model.slots[i]):
                    partial.append((len(miss), i, miss))
            partial.sort(key=lambda x: (x[0], x[1]))
            for n_miss, i, miss in partial:
                if n_miss <= budget and all(self._reach(s) <= t for s in miss):
                    out.append(i)
                    budget -= n_miss
        res = tuple(sorted(out))
        self._memo[key] = res
        return res

    def _reach(self, slot: int) -> int:
        """Steps from the nearest robot not yet planned to ``slot``."""
        got = self._reach_memo.get(slot)
        if got is None:
            dmap = self.cache.to(self.grid.xy(slot))
            got = min((dmap[w] for w in self.waiting if dmap[w] >= 0), default=10**9)
            self._reach_memo[slot] = got
        return got


def plan_robot(
    model: InfoModel,
    grid: Grid,
    start: int,
    committed: Committed,
    eps: float,
    delta: int,
    budget: Budget,
) -> list[int]:
    """RVI for one robot given the committed plans: its cells at steps ``0..T``."""
    T = committed.horizon
    blocked = set(committed.waiting)
    layer = [_Node(start, model.root(), 0.0, 0, model.entropy(model.root()), None)]
    seen: dict[tuple[Info, tuple[int, ...]], tuple[Info, float]] = {}  # I' and H(I') memo
    for t in range(1, T + 1):
        occ_now = committed.occupied(t)
        prev = {p[t - 1]: p[t] for p in committed.fixed}  # swap check: who leaves where
        children: list[_Node] = []
        for node in layer:
            budget.charge(1)
            for c in moves(grid, node.cell):
                if c in occ_now or c in blocked:
                    continue
                if prev.get(c) == node.cell and c != node.cell:
                    continue  # would swap with a committed robot
                lms = committed.credited(t, c)
                got = seen.get((node.info, lms))
                if got is None:
                    nxt_info = model.step(node.info, lms)
                    got = seen[(node.info, lms)] = (nxt_info, model.entropy(nxt_info))
                info, h = got
                m = node.m + (c != node.cell)
                children.append(_Node(c, info, node.g + h, m, h, node))
        children.sort(key=lambda n: (n.h, n.g, n.m, n.cell))
        nxt = _Layer(eps, delta, grid, model)
        for ch in children:
            nxt.add(ch)
        layer = nxt.nodes()
    best = min(layer, key=lambda n: (n.g, n.m, n.cell))
    path: list[int] = []
    cur: _Node | None = best
    while cur is not None:
        path.append(cur.cell)
        cur = cur.parent
    return path[::-1]


def coordinate_descent(
    model: InfoModel,
    grid: Grid,
    cache: DistanceCache,
    starts: Sequence[int],
    config: ArviConfig,
    eps: float,
    delta: int,
    budget: Budget,
    out: list[list[int]],
) -> None:
    """One ARVI pass: robots ``0..n-1`` in turn, each given those before; fills ``out``.

    ``out`` starts with every robot holding; a budget hit leaves the rest holding. Further
    sweeps (:attr:`ArviConfig.sweeps`) replan each robot given all the others' plans and
    keep the new plan only if the joint value improves.
    """
    T = config.horizon
    for i in range(len(starts)):
        com = Committed(model, cache, grid, T, out[:i], list(starts[i + 1 :]), config.optimistic)
        out[i] = plan_robot(model, grid, starts[i], com, eps, delta, budget)
    for _ in range(config.sweeps - 1):
        improved = False
        for i in range(len(starts)):
            com = Committed(model, cache, grid, T, out[:i] + out[i + 1 :], [], False)
            cand = plan_robot(model, grid, starts[i], com, eps, delta, budget)
            if joint_value(model, [*out[:i], cand, *out[i + 1 :]]) < joint_value(model, out):
                out[i] = cand
                improved = True
        if not improved:
            break


class ArviPolicy:
    """Stage-1 policy: one ARVI plan per round, executed up to its first observation."""

    name = "arvi"

    def __init__(self, domain: Domain, robots: int, *, config: ArviConfig | None = None) -> None:
        self.domain = domain
        self.robots = robots
        self.config = config or ArviConfig()
        self.cache = DistanceCache(domain.grid)
        self.log: list[PlanStats] = []

    def plan(
        self, state: InferenceState, config: ArviConfig | None = None
    ) -> tuple[list[list[int]], PlanStats] | None:
        """The anytime ARVI joint plan (cells per robot and step) for ``state``."""
        cfg = config or self.config
        grid = self.domain.grid
        n = len(state.positions)
        model = InfoModel.of(self.domain, state.belief, state.failed | state.observed, n)
        if not model.active:
            return None
        starts = cells_of(grid, state.positions)
        budget = Budget(cfg.seconds, cfg.max_expansions)
        t0 = time.monotonic()
        best: list[list[int]] | None = None
        best_val = (float("inf"), float("inf"))
        reason = StopReason.SOLVED
        passes = 0
        for eps, delta in zip(cfg.epsilons, cfg.deltas, strict=True):
            joint = [[s] * (cfg.horizon + 1) for s in starts]
            try:
                coordinate_descent(model, grid, self.cache, starts, cfg, eps, delta, budget, joint)
            except BudgetExceeded as exc:
                reason = exc.reason
                if best is None:  # anytime: the partial pass is all there is
                    best, best_val = joint, joint_value(model, joint)
                break
            passes += 1
            val = joint_value(model, joint)
            if val < best_val:
                best, best_val = joint, val
        assert best is not None
        stats = PlanStats(
            reason, budget.expansions, time.monotonic() - t0, passes, best_val[0], best_val[1]
        )
        return best, stats

    def targets(self, state: InferenceState, rng: random.Random) -> Targets | None:
        """Plan with horizon ``T``; if nobody would move, with ``2T`` (up to ``max_horizon``)."""
        del rng  # ARVI is deterministic
        cfg = self.config
        n = len(state.positions)
        model = InfoModel.of(self.domain, state.belief, state.failed | state.observed, n)
        while True:
            got = self.plan(state, cfg)
            if got is None:
                return None
            joint, stats = got
            self.log.append(stats)
            gain = first_gain(model, joint)
            if gain is None:  # nothing real within T: go where the optimistic plans lead
                tg = to_targets(self.domain.grid, joint, cfg.horizon, ())
            else:
                tg = to_targets(self.domain.grid, joint, gain[0], gain[1])
                if tg is None:  # noisy: the plan reads where the team stands, read again
                    tg = hold_to_reread(self.domain, state.belief, joint, gain[1])
            if tg is not None or cfg.horizon >= cfg.max_horizon:
                return tg
            cfg = replace(cfg, horizon=min(2 * cfg.horizon, cfg.max_horizon))
