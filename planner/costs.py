"""Multi-objective cost layers, lexicographic orders, and the exact packing of cost vectors.

Cost convention (issue #2)
--------------------------
An action (move or wait) taken at time ``t`` costs, on each objective, the layer value of
the cell occupied at ``t + 1`` (a wait may use a per-objective override instead). A robot's
path cost is the sum of its action costs up to its *final* arrival at its goal; staying
there afterwards is free. A layer of ones therefore is "time to goal" and reproduces
standard sum-of-costs MAPF.

Exactness
---------
Layers hold non-negative integers. When any layer (or wait cost) is non-integer, every
*action cost* is quantised to a multiple of the quantum ``1 / FLOAT_SCALE`` (10^-6 of the
layer's unit) by :func:`quantise`, the one rounding in the project; a path's cost is the
exact integer sum of its quantised action costs. The planners, the validator
(:mod:`planner.validate`) and every reported figure use this one arithmetic, so a planner's
claimed cost and the validator's recomputed cost are equal, not merely close: a path of 44
steps on a layer of 1/3 costs ``44 * 333333 / 10^6 = 14.666652``, not ``14.666...67``.
Reported costs are converted back to the layer's unit by :meth:`CostModel.to_units`: an
integer for an objective whose layer (and wait cost) is integral, a float otherwise, so each
objective has one cost type everywhere.

The searches never compare tuples. Under an order ``theta`` (a permutation of objective
indices, highest priority first) a vector ``c`` is *packed* into the single integer
``sum(c[theta[r]] * B**(m - 1 - r))`` where ``B = 2**bits`` exceeds any sum a search can
form. Packing is an order isomorphism from (N^m, lexicographic under theta) onto a subset
of (N, <) as long as every component stays below ``B``, which :class:`Packing` guarantees
by choosing ``bits`` from the largest cell cost plus a 2^40 head-room on the number of
summed actions; :meth:`Packing.unpack` checks the bound. So a scalar A* on packed costs
*is* lexicographic A*, and no scalarisation weight has to be guessed.

When no objective is strictly positive on every action, a hidden last objective
"number of actions until final arrival" is appended as a tie-breaker. It only refines the
order (a lexicographic optimum of the extended vector is a lexicographic optimum of the
user's vector) and makes path length count last, so zero-cost wandering is never chosen.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from planner.errors import InvalidProblem
from planner.grid import Grid

FLOAT_SCALE = 1_000_000
HEADROOM_BITS = 40

Number = int | float


def quantise(value: float, scale: int) -> int:
    """``value`` in quanta of ``1 / scale``: the one rounding of an action cost.

    Rounds half to even (as :func:`numpy.rint`, which :class:`CostModel` applies to whole
    layers with the same result).

    >>> quantise(1 / 3, FLOAT_SCALE), quantise(0.25, FLOAT_SCALE), quantise(7, 1)
    (333333, 250000, 7)
    """
    return int(np.rint(float(value) * scale))


@dataclass(frozen=True, eq=False)
class Objective:
    """One objective: a name and a per-cell layer shaped like the grid (``layer[y, x]``)."""

    name: str
    layer: np.ndarray
    wait_cost: Number | None = None

    def __post_init__(self) -> None:
        arr = np.asarray(self.layer, dtype=np.float64)
        if arr.ndim != 2:
            raise InvalidProblem(f"objective {self.name!r}: layer must be 2-D, got {arr.ndim}-D")
        if not np.all(np.isfinite(arr)):
            raise InvalidProblem(f"objective {self.name!r}: layer has non-finite values")
        if np.any(arr < 0):
            raise InvalidProblem(f"objective {self.name!r}: costs must be non-negative")
        if self.wait_cost is not None and not (self.wait_cost >= 0):
            raise InvalidProblem(f"objective {self.name!r}: wait cost must be non-negative")
        arr = arr.copy()
        arr.setflags(write=False)
        object.__setattr__(self, "layer", arr)

    @functools.cached_property
    def integral(self) -> bool:
        """Whether every layer value (and the wait cost) is a whole number."""
        ints = bool(np.all(self.layer == np.round(self.layer)))
        return ints and (self.wait_cost is None or float(self.wait_cost).is_integer())


@dataclass(frozen=True, eq=False)
class CostModel:
    """The n objectives of a problem, all layers shaped like ``grid``."""

    grid: Grid
    objectives: tuple[Objective, ...]
    scale: int = field(init=False)
    #: ``move[i][cell]``: integer (quantised) cost on objective i of entering ``cell``.
    move: tuple[tuple[int, ...], ...] = field(init=False, repr=False)
    #: ``wait[i][cell]``: integer cost on objective i of waiting at ``cell``.
    wait: tuple[tuple[int, ...], ...] = field(init=False, repr=False)
    #: ``move`` and ``wait`` as read-only int64 arrays, one per objective (the arrays the
    #: tuples are made from; what vectorised code reads)
    move_arrays: tuple[np.ndarray, ...] = field(init=False, repr=False)
    wait_arrays: tuple[np.ndarray, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        objs = tuple(self.objectives)
        if not objs:
            raise InvalidProblem("at least one objective is required")
        names = [o.name for o in objs]
        if len(set(names)) != len(names):
            raise InvalidProblem(f"objective names must be unique, got {names}")
        shape = (self.grid.height, self.grid.width)
        for o in objs:
            if o.layer.shape != shape:
                raise InvalidProblem(
                    f"objective {o.name!r}: layer is {o.layer.shape[1]}x{o.layer.shape[0]}"
                    f" (WxH), the map is {self.grid.width}x{self.grid.height}"
                )
        scale = 1 if all(o.integral for o in objs) else FLOAT_SCALE
        move, wait, move_a, wait_a = [], [], [], []
        for o in objs:
            q = np.rint(o.layer.ravel() * scale).astype(np.int64)  # == quantise, per cell
            q.setflags(write=False)
            mv = tuple(q.tolist())
            move.append(mv)
            move_a.append(q)
            if o.wait_cost is None:
                wait.append(mv)
                wait_a.append(q)
            else:
                w = quantise(float(o.wait_cost), scale)
                wq = np.full(q.shape, w, dtype=np.int64)
                wq.setflags(write=False)
                wait.append(tuple(w for _ in mv))
                wait_a.append(wq)
        object.__setattr__(self, "objectives", objs)
        object.__setattr__(self, "scale", scale)
        object.__setattr__(self, "move", tuple(move))
        object.__setattr__(self, "wait", tuple(wait))
        object.__setattr__(self, "move_arrays", tuple(move_a))
        object.__setattr__(self, "wait_arrays", tuple(wait_a))

    @classmethod
    def unit(cls, grid: Grid, name: str = "time") -> CostModel:
        """One objective of ones: sum-of-costs MAPF."""
        return cls(grid, (Objective(name, np.ones((grid.height, grid.width))),))

    @property
    def n(self) -> int:
        return len(self.objectives)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.objectives)

    def action_cost(self, frm: int, to: int) -> tuple[int, ...]:
        """Quantised cost vector (objective order) of the action ``frm -> to``."""
        table = self.wait if frm == to else self.move
        return tuple(t[to] for t in table)

    def to_units(self, vec: Sequence[int]) -> tuple[Number, ...]:
        """Convert a quantised vector back to the layers' units.

        An integral objective's component is an ``int`` (its quantised costs are whole
        multiples of the scale), any other a ``float``: one type per objective.
        """
        if self.scale == 1:
            return tuple(int(v) for v in vec)
        return tuple(
            int(v) // self.scale if o.integral else int(v) / self.scale
            for o, v in zip(self.objectives, vec, strict=True)
        )

    def quantised(self, vec: Sequence[Number]) -> tuple[int, ...]:
        """Inverse of :meth:`to_units`: a vector in layer units as whole quanta."""
        return tuple(quantise(float(v), self.scale) for v in vec)

    def order(self, order: Sequence[int] | None = None) -> LexOrder:
        """Validate ``order`` (default ``0, 1, ..., n-1``) against this model."""
        return LexOrder.of(order if order is not None else range(self.n), self.n)

    def order_by_names(self, names: Sequence[str]) -> LexOrder:
        index = {nm: i for i, nm in enumerate(self.names)}
        try:
            return LexOrder.of([index[nm] for nm in names], self.n)
        except KeyError as exc:
            raise InvalidProblem(f"unknown objective {exc.args[0]!r}; have {self.names}") from None


@dataclass(frozen=True)
class LexOrder:
    """A strict lexicographic order: a permutation of objective indices, highest first."""

    ranks: tuple[int, ...]

    @classmethod
    def of(cls, order: Sequence[int] | range, n: int) -> LexOrder:
        ranks = tuple(int(i) for i in order)
        if sorted(ranks) != list(range(n)):
            raise InvalidProblem(
                f"order {list(ranks)} is not a permutation of the objective indices 0..{n - 1}"
            )
        return cls(ranks)

    def key(self, vec: Sequence[Number]) -> tuple[Number, ...]:
        """``vec`` rearranged so that Python's tuple comparison is this order."""
        return tuple(vec[i] for i in self.ranks)


@dataclass(frozen=True, eq=False)
class Packing:
    """Exact packing of cost vectors under one order into Python integers (see module doc)."""

    costs: CostModel
    order: LexOrder
    hidden_time: bool = field(init=False)
    bits: int = field(init=False)
    #: packed cost of entering each cell (``move``) and of waiting at it (``wait``).
    move: tuple[int, ...] = field(init=False, repr=False)
    wait: tuple[int, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        cm = self.costs
        mvs, wts = cm.move_arrays, cm.wait_arrays
        strictly_positive = any(
            int(mvs[i].min()) > 0 and int(wts[i].min()) > 0 for i in range(cm.n)
        )
        hidden = not strictly_positive
        vmax = max(max(int(a.max()) for a in mvs), max(int(a.max()) for a in wts), 1)
        bits = int(vmax).bit_length() + HEADROOM_BITS
        ranks = list(self.order.ranks)
        m = len(ranks) + (1 if hidden else 0)
        tw = 1 if hidden else 0
        if bits * m <= 62:  # every packed step fits an int64: pack whole arrays at once
            move_a = np.full(cm.grid.size, tw, dtype=np.int64)
            wait_a = move_a.copy()
            for r, obj in enumerate(ranks):
                shift = bits * (m - 1 - r)
                move_a += mvs[obj] << shift
                wait_a += wts[obj] << shift
            move, wait = tuple(move_a.tolist()), tuple(wait_a.tolist())
        else:  # Python integers, one objective at a time
            mv_l, wt_l = [tw] * cm.grid.size, [tw] * cm.grid.size
            for r, obj in enumerate(ranks):
                wgt = 1 << (bits * (m - 1 - r))
                mv_l = [a + b * wgt for a, b in zip(mv_l, cm.move[obj], strict=True)]
                wt_l = [a + b * wgt for a, b in zip(wt_l, cm.wait[obj], strict=True)]
            move, wait = tuple(mv_l), tuple(wt_l)
        object.__setattr__(self, "hidden_time", hidden)
        object.__setattr__(self, "bits", bits)
        object.__setattr__(self, "move", move)
        object.__setattr__(self, "wait", wait)

    @functools.cached_property
    def tiers(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-cell step costs as packed tiers, highest first: ``(move, wait)``, int64
        arrays of shape ``(cells, width)`` (the hidden action count last, when there is one).
        Read-only; ``move[:, -1]`` is the last tier of every ``self.move``."""
        cm = self.costs
        ranks = list(self.order.ranks)
        move = [cm.move_arrays[i] for i in ranks]
        wait = [cm.wait_arrays[i] for i in ranks]
        if self.hidden_time:
            ones = np.ones(cm.grid.size, dtype=np.int64)
            move.append(ones)
            wait.append(ones)
        out = (np.stack(move, axis=1), np.stack(wait, axis=1))
        for a in out:
            a.setflags(write=False)
        return out

    @property
    def width(self) -> int:
        """Number of packed components (objectives plus the hidden tie-breaker)."""
        return self.costs.n + (1 if self.hidden_time else 0)

    def unpack(self, packed: int) -> tuple[int, ...]:
        """Quantised cost vector in *objective* order (hidden component dropped)."""
        mask = (1 << self.bits) - 1
        comps = []
        v = packed
        for _ in range(self.width):
            comps.append(v & mask)
            v >>= self.bits
        if v:
            raise OverflowError("packed cost exceeds the packing bound")
        comps.reverse()  # now in rank order (highest priority first), hidden last
        out = [0] * self.costs.n
        for r, obj in enumerate(self.order.ranks):
            out[obj] = comps[r]
        return tuple(out)

    def pack(self, vec: Sequence[int], actions: int = 0) -> int:
        """Inverse of :meth:`unpack` for a quantised vector in objective order."""
        m = self.width
        out = actions if self.hidden_time else 0
        for r, obj in enumerate(self.order.ranks):
            out += int(vec[obj]) << (self.bits * (m - 1 - r))
        return out
