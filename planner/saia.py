"""SAIA: sampling-based information acquisition (Kantaros, Schlotfeldt, Atanasov, Pappas 2021).

Paper notation -> code
----------------------
The published planner grows a directed tree ``G = {V, E}`` over joint robot states and
the hidden state's covariance, node ``q(t) = [p(t), Sigma(t)]``, from the root ``q(0)``:

* ``V`` is partitioned into groups ``V_k`` of nodes that share the joint robot state
  ``p``. Each iteration samples a group ``k_rand ~ f_V`` (biased toward the group holding
  the most informative node), then a joint control ``u_new ~ f_U`` (biased toward
  controls that drive robots toward informative targets), and applies ``u_new`` to every
  node of ``V_{k_rand}``: ``p_new`` from the robot dynamics, ``Sigma_new`` from the
  Kalman/Riccati map of ``Sigma_rand``. A node is added only if its motion is feasible.
* Uncertainty is accumulated along each branch, ``J = sum_t det Sigma(t)``; the planner
  returns the branch that meets the accuracy target with least cost. The tree is
  probabilistically complete and asymptotically optimal (every feasible control has
  positive probability under ``f_V`` and ``f_U``); it is re-grown online in a receding
  horizon.

The adaptation to MR-CUSSP (:mod:`planner.stage1_info` maps ``Sigma`` to the
information state ``I``):

* Node ``[p, I, g, depth]``: ``p`` the joint cells, ``I`` the information state carried
  along the branch (each added node applies the observations of the landmarks whose slots
  ``p_new`` fills), ``g = sum H(I)`` along the branch. Groups ``V_k``: nodes with the same
  ``p`` (:attr:`SaiaTree.groups`).
* ``f_V`` (:meth:`SaiaTree._pick_group`): with probability :attr:`SaiaConfig.p_node` the
  group of the most informative expandable node (least ``H(I)``, then least ``g``), else
  a group uniformly.
* ``f_U`` (:meth:`SaiaTree._sample_control`): each robot is *informed* with probability
  :attr:`SaiaConfig.p_informed`. Landmarks are drawn without replacement with probability
  proportional to their expected entropy reduction under the group's best ``I`` (sampling
  biased toward informative landmarks); each drawn landmark takes, slot by slot, the
  nearest informed robots still free, while enough are left for all its slots. Uninformed
  robots take one uniformly sampled move (wait or a neighbour). **Changed:** because an
  observation needs all ``k`` slots filled at once, one sample is extended step by step
  (each step a tree node, as in RRT's extend) until its informed robots stand on their
  slots, instead of one single-step control per sample: single steps toward a landmark
  resampled at every step almost never bring ``k`` robots together. **Changed:** a joint
  step with a vertex or swap conflict is repaired (conflicting movers wait,
  :func:`planner.stage1_info.repair`) instead of rejected: with many robots nearly every
  sample would be rejected. Every collision-free joint step keeps a positive probability
  (all robots uninformed: one step), so completeness is unchanged.
* A child equal in ``(p, I)`` to a node of its group with no more ``g`` and depth is not
  added (it can reach nothing that node cannot); no other pruning.
* Branch selection: least final ``H``, then least ``g``, then shallowest. Execution is
  receding-horizon: robots go to their cells at the branch's first step that observes
  something new, then the executor updates the belief and a new tree is grown. Noisy
  landmarks: a branch whose first observation needs nobody to move is a re-read of the
  landmark the team stands on (:func:`planner.stage1_info.hold_to_reread`), not "no targets".
* Budget per round: at least :attr:`SaiaConfig.samples` iterations, and more (up to
  :attr:`SaiaConfig.max_samples`) while no branch gains information; the deadline and
  expansion budget stop it earlier. :attr:`SaiaPolicy.log` says why each round stopped.

Guarantee
---------
Never infers a wrong context. On a fixed seed the tree after ``N + 1`` samples extends
the tree after ``N``, so the best branch's value never gets worse with more samples; as
samples grow it reaches the optimum over all collision-free joint move sequences up to
the horizon with probability approaching 1 (reached on the tested tiny instances). May
fail to collapse (status ``undetermined``: no informative branch found within the budget,
or the round/step limits). Deterministic given the run's seed (the ``random.Random``
passed in by :func:`planner.executor.run_inference`).
"""

from __future__ import annotations

import random
import time
from collections.abc import Sequence
from dataclasses import dataclass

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
    moves,
    repair,
    step_toward,
    to_targets,
)


@dataclass(frozen=True)
class SaiaConfig:
    """Parameters of SAIA (see the module docstring)."""

    samples: int = 1500  #: iterations per round (minimum)
    max_samples: int = 20_000  #: iterations per round while no branch gains information
    horizon: int = 80  #: deepest branch
    p_node: float = 0.8  #: f_V: probability of expanding the best node's group
    p_informed: float = 0.8  #: f_U: probability a robot heads for a sampled landmark
    seconds: float = 60.0  #: deadline of one planning round
    max_expansions: int = 2_000_000  #: tree nodes added in one planning round

    def __post_init__(self) -> None:
        if self.samples < 1 or self.max_samples < self.samples or self.horizon < 1:
            raise InvalidProblem("SAIA needs 1 <= samples <= max_samples and horizon >= 1")
        if not (0.0 <= self.p_node <= 1.0 and 0.0 <= self.p_informed <= 1.0):
            raise InvalidProblem("SAIA probabilities p_node, p_informed must be in [0, 1]")


@dataclass(frozen=True)
class _TNode:
    cells: tuple[int, ...]
    info: Info
    h: float
    g: float
    depth: int
    parent: int  #: index of the parent node, -1 at the root


class SaiaTree:
    """The sampling-based tree of one planning round."""

    def __init__(
        self,
        model: InfoModel,
        grid: Grid,
        cache: DistanceCache,
        starts: Sequence[int],
        config: SaiaConfig,
        rng: random.Random,
        budget: Budget,
    ) -> None:
        self.model, self.grid, self.cache = model, grid, cache
        self.config, self.rng, self.budget = config, rng, budget
        root = model.root()
        self.nodes: list[_TNode] = [_TNode(tuple(starts), root, model.entropy(root), 0.0, 0, -1)]
        self.groups: dict[tuple[int, ...], list[int]] = {self.nodes[0].cells: [0]}
        self.order: list[tuple[int, ...]] = [self.nodes[0].cells]
        self.frontier = 0  #: best expandable node for f_V
        self.samples = 0

    # -- growth ----------------------------------------------------------------------------
    def grow(self, n: int) -> None:
        """Draw ``n`` more samples (raises ``BudgetExceeded`` at the budget)."""
        for _ in range(n):
            self.budget.check()
            self.samples += 1
            key = self._pick_group()
            group = self.groups[key]
            ref = min((self.nodes[i] for i in group), key=lambda q: (q.h, q.g))
            goals, first = self._sample_control(key, ref.info)
            cells, parents = key, list(group)
            while parents:  # extend the sampled control until its robots reach their slots
                want = [goals.get(r, first[r]) for r in range(len(cells))]
                intended = [
                    step_toward(self.grid, self.cache, c, w, self.rng) if r in goals else w
                    for r, (c, w) in enumerate(zip(cells, want, strict=True))
                ]
                new = repair(cells, intended)
                if new == cells and cells != key:
                    break  # arrived (or blocked)
                done = self.model.completed(frozenset(new))
                children = []
                for i in parents:
                    q = self.nodes[i]
                    if q.depth >= self.config.horizon:
                        continue
                    info = self.model.step(q.info, done)
                    h = self.model.entropy(info)
                    idx = self._add(_TNode(new, info, h, q.g + h, q.depth + 1, i))
                    if idx is not None:
                        children.append(idx)
                first = new  # robots without a slot move once, then wait
                cells, parents = new, children
                if all(new[r] == goals[r] for r in goals):
                    break

    def _add(self, q: _TNode) -> int | None:
        group = self.groups.get(q.cells)
        if group is None:
            group = self.groups[q.cells] = []
            self.order.append(q.cells)
        for j in group:
            o = self.nodes[j]
            if o.info == q.info and o.g <= q.g and o.depth <= q.depth:
                return None
        self.budget.charge(1)
        self.nodes.append(q)
        idx = len(self.nodes) - 1
        group.append(idx)
        f = self.nodes[self.frontier]
        if q.depth < self.config.horizon and (
            f.depth >= self.config.horizon or (q.h, q.g) < (f.h, f.g)
        ):
            self.frontier = idx
        return idx

    def _pick_group(self) -> tuple[int, ...]:
        """``f_V``: the best expandable node's group, else a uniform group."""
        if self.rng.random() < self.config.p_node:
            return self.nodes[self.frontier].cells
        return self.order[self.rng.randrange(len(self.order))]

    def _sample_control(
        self, cells: tuple[int, ...], info: Info
    ) -> tuple[dict[int, int], tuple[int, ...]]:
        """``f_U``: slots for the informed robots, a first move for the others.

        Each robot is informed with probability ``p_informed``. Landmarks are drawn without
        replacement with probability proportional to their expected entropy reduction
        under ``info``; each drawn landmark takes, slot by slot, its nearest informed robot
        not yet given a slot, while enough are left for all its slots. The other robots
        sample one of their 5 moves uniformly (informed robots left over wait).
        """
        m, rng, grid = self.model, self.rng, self.grid
        informed = [r for r in range(len(cells)) if rng.random() < self.config.p_informed]
        first = tuple(
            c if r in informed else rng.choice(moves(grid, c)) for r, c in enumerate(cells)
        )
        pool = [(i, m.reduction(info, i)) for i in m.active]
        pool = [(i, w) for i, w in pool if w > 1e-12]
        free = list(informed)
        goals: dict[int, int] = {}
        while pool and free:
            k = rng.choices(range(len(pool)), [w for _, w in pool])[0]
            lm = pool.pop(k)[0]
            if len(m.slots[lm]) > len(free):
                continue
            for s in m.slots[lm]:
                r = min(free, key=lambda r: (self._dist(cells[r], s), r))
                if self._dist(cells[r], s) >= 10**9:
                    continue
                free.remove(r)
                goals[r] = s
        return goals, first

    def _dist(self, cell: int, slot: int) -> int:
        d = self.cache.to(self.grid.xy(slot))[cell]
        return d if d >= 0 else 10**9

    # -- answers ---------------------------------------------------------------------------
    def best(self) -> int:
        """Index of the best node: least ``H``, then least ``g``, then shallowest."""
        return min(
            range(len(self.nodes)),
            key=lambda i: (self.nodes[i].h, self.nodes[i].g, self.nodes[i].depth, i),
        )

    def value(self) -> tuple[float, float]:
        """``(H, g)`` of the best branch."""
        q = self.nodes[self.best()]
        return q.h, q.g

    def branch(self, idx: int) -> list[tuple[int, ...]]:
        """Joint cells from the root to node ``idx``."""
        out = []
        while idx >= 0:
            out.append(self.nodes[idx].cells)
            idx = self.nodes[idx].parent
        return out[::-1]


class SaiaPolicy:
    """Stage-1 policy: one SAIA tree per round, best branch executed to its first observation."""

    name = "saia"

    def __init__(self, domain: Domain, robots: int, *, config: SaiaConfig | None = None) -> None:
        self.domain = domain
        self.robots = robots
        self.config = config or SaiaConfig()
        self.cache = DistanceCache(domain.grid)
        self.log: list[PlanStats] = []

    def tree(self, state: InferenceState, rng: random.Random) -> SaiaTree | None:
        """Grow this round's tree (``None``: no informative landmark left)."""
        cfg = self.config
        model = InfoModel.of(
            self.domain, state.belief, state.failed | state.observed, len(state.positions)
        )
        if not model.active:
            return None
        t0 = time.monotonic()
        budget = Budget(cfg.seconds, cfg.max_expansions)
        tree = SaiaTree(
            model,
            self.domain.grid,
            self.cache,
            cells_of(self.domain.grid, state.positions),
            cfg,
            rng,
            budget,
        )
        h0 = tree.nodes[0].h
        reason = StopReason.SOLVED
        try:
            tree.grow(cfg.samples)
            while tree.value()[0] >= h0 and tree.samples < cfg.max_samples:
                tree.grow(min(cfg.samples, cfg.max_samples - tree.samples))
            if tree.value()[0] >= h0:
                reason = StopReason.EXHAUSTED
        except BudgetExceeded as exc:
            reason = exc.reason
        h, g = tree.value()
        self.log.append(
            PlanStats(reason, budget.expansions, time.monotonic() - t0, tree.samples, g, h)
        )
        return tree

    def targets(self, state: InferenceState, rng: random.Random) -> Targets | None:
        tree = self.tree(state, rng)
        if tree is None:
            return None
        path = tree.branch(tree.best())
        joint = [[p[r] for p in path] for r in range(len(state.positions))]
        gain = first_gain(tree.model, joint)
        if gain is None:
            return None
        t, lms = gain
        tg = to_targets(self.domain.grid, joint, t, lms)
        if tg is None:  # noisy: the branch reads where the team stands, read again
            tg = hold_to_reread(self.domain, state.belief, joint, lms)
        return tg
