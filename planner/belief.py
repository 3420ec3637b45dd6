"""Beliefs over contexts, the paper's belief update (Eq. 1) and its entropy.

Paper notation -> code
----------------------
* ``C = {c_1, ..., c_m}``: the contexts, :attr:`Belief.contexts` (names, in domain order).
* ``b(c)``: :attr:`Belief.probs` (floats that sum to 1).
* ``Omega_l``: a landmark's observation set, a tuple of members (frozensets of context
  names) that cover the contexts (a partition or a cover).
* Observation function: at landmark ``l`` with its required team in place under true
  context ``c*``, the observation is ``omega = observe(Omega_l, c*)``, the *first* member
  of ``Omega_l`` (in file order) that contains ``c*``. ``O(omega | c) = 1`` if ``c`` is in
  ``omega`` and 0 otherwise.
* Eq. 1: ``b'(c) = O(omega | c) b(c) / sum_c' O(omega | c') b(c')``: :func:`update`, the
  belief restricted to ``omega`` and renormalised.
* ``H(b) = |{c : b(c) > 0}| - 1``: :func:`entropy` (0 exactly when the belief has
  collapsed onto one context).

Guarantee
---------
Because ``observe`` always returns a member that contains the true context, a belief that
starts with ``b(c*) > 0`` keeps ``b(c*) > 0`` after any sequence of updates: the support
only shrinks and never loses the true context, so a collapsed belief names ``c*``.
:func:`update` raises :class:`InvalidProblem` instead of returning an empty belief.

Example
-------
>>> b = Belief.uniform(("a", "b", "c"))
>>> entropy(b)
2
>>> b2 = update(b, frozenset({"a", "c"}))
>>> b2.probs, entropy(b2)
((0.5, 0.0, 0.5), 1)
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from planner.errors import InvalidProblem

Member = frozenset[str]


@dataclass(frozen=True)
class Belief:
    """A probability distribution over named contexts."""

    contexts: tuple[str, ...]
    probs: tuple[float, ...]

    def __post_init__(self) -> None:
        ctx = tuple(str(c) for c in self.contexts)
        probs = tuple(float(p) for p in self.probs)
        if not ctx:
            raise InvalidProblem("a belief needs at least one context")
        if len(set(ctx)) != len(ctx):
            raise InvalidProblem(f"context names must be unique, got {list(ctx)}")
        if len(probs) != len(ctx):
            raise InvalidProblem(f"{len(probs)} probabilities for {len(ctx)} contexts")
        if any(not (p >= 0.0) or p != p for p in probs):
            raise InvalidProblem(f"probabilities must be non-negative numbers, got {probs}")
        total = sum(probs)
        if not (total > 0.0):
            raise InvalidProblem("a belief must give some context a positive probability")
        if abs(total - 1.0) > 1e-9:
            probs = tuple(p / total for p in probs)
        object.__setattr__(self, "contexts", ctx)
        object.__setattr__(self, "probs", probs)

    @classmethod
    def uniform(cls, contexts: Sequence[str]) -> Belief:
        n = len(contexts)
        return cls(tuple(contexts), tuple(1.0 / n for _ in range(n)) if n else ())

    @classmethod
    def of(cls, contexts: Sequence[str], weights: Sequence[float] | None) -> Belief:
        """``weights`` normalised (uniform when ``None``)."""
        if weights is None:
            return cls.uniform(contexts)
        return cls(tuple(contexts), tuple(weights))

    def prob(self, context: str) -> float:
        return self.probs[self.index(context)]

    def index(self, context: str) -> int:
        try:
            return self.contexts.index(context)
        except ValueError:
            raise InvalidProblem(
                f"unknown context {context!r}; have {list(self.contexts)}"
            ) from None

    @property
    def support(self) -> frozenset[str]:
        """The contexts with positive probability."""
        return frozenset(c for c, p in zip(self.contexts, self.probs, strict=True) if p > 0.0)

    @property
    def collapsed(self) -> bool:
        return entropy(self) == 0

    def most_likely(self) -> str:
        """The context of highest probability (ties: first in domain order)."""
        best = max(self.probs)
        return self.contexts[self.probs.index(best)]


def entropy(belief: Belief) -> int:
    """``H(b)``: number of contexts with ``b(c) > 0``, minus 1."""
    return sum(1 for p in belief.probs if p > 0.0) - 1


def observe(members: Sequence[Member], true_context: str) -> Member:
    """The observation under ``true_context``: the first member that contains it."""
    for m in members:
        if true_context in m:
            return m
    raise InvalidProblem(f"context {true_context!r} is in no member of the observation set")


def update(belief: Belief, observation: Iterable[str]) -> Belief:
    """Eq. 1: ``belief`` restricted to ``observation`` and renormalised."""
    obs = frozenset(observation)
    unknown = obs - set(belief.contexts)
    if unknown:
        raise InvalidProblem(f"observation names unknown contexts {sorted(unknown)}")
    weights = [p if c in obs else 0.0 for c, p in zip(belief.contexts, belief.probs, strict=True)]
    total = sum(weights)
    if not (total > 0.0):
        raise InvalidProblem(
            f"observation {sorted(obs)} has probability 0 under the belief"
            f" (support {sorted(belief.support)})"
        )
    return Belief(belief.contexts, tuple(w / total for w in weights))


def expected_entropy_after(belief: Belief, members: Sequence[Member]) -> float:
    """``E_c~b [ H(update(b, observe(Omega, c))) ]`` (each context's own observation)."""
    out = 0.0
    for c, p in zip(belief.contexts, belief.probs, strict=True):
        if p <= 0.0:
            continue
        out += p * entropy(update(belief, observe(members, c)))
    return out


def entropy_reduction(belief: Belief, members: Sequence[Member]) -> float:
    """Expected reduction of ``H`` from one observation with the set ``members``."""
    return float(entropy(belief)) - expected_entropy_after(belief, members)
