"""Destroy heuristics of MAPF-LNS (Li et al. 2021), chosen adaptively (ALNS).

A neighbourhood is a small set of robots whose paths are released and replanned while
every other robot stays fixed. Kinds (:class:`Kind`):

* ``COST``: robots far above their own optimum, drawn with probability proportional to
  their *delay* (packed cost minus packed optimum: the leading objective dominates);
* ``RANDOM_WALK``: MAPF-LNS's agent-based heuristic: from the most delayed robot not
  chosen lately, random walks along its path collect the robots whose paths meet it;
* ``AREA``: MAPF-LNS's map-based heuristic: the robots that visit a breadth-first region
  grown around a random intersection cell (degree >= 3);
* ``RANDOM``: robots drawn uniformly (MAPF-LNS's baseline heuristic).

Any of them may be extended by :func:`with_goal_crossers` (the robots that stand on a
released robot's goal after its solo arrival), which lets LNS undo PIBT's push-offs.

:class:`Adaptive` keeps one weight per kind and draws a kind by roulette; after each
iteration ``w <- (1 - gamma) w + gamma r`` with ``r`` the improvement in units of the
leading objective per released robot (as MAPF-LNS, but on the leading tier of the packed
cost; a floor keeps every kind alive). The same roulette, over :data:`SIZES`, picks how
many robots to release (adaptive neighbourhood sizes in the manner of BALANCE, Phan et al.
AAAI 2024, with ALNS weights in place of its bandits), rewarded by the improvement per
thousand LA* expansions spent: large neighbourhoods escape where small ones stall, small
ones are cheap where many robots are nearly optimal already.

>>> a = Adaptive(random.Random(0))
>>> a.update(Kind.COST, 4.0); a.weights[Kind.COST] > a.weights[Kind.AREA]
True
"""

from __future__ import annotations

import random
from collections.abc import Iterable, Sequence
from enum import Enum
from typing import Generic, TypeVar

from planner.grid import Grid


class Kind(str, Enum):
    COST = "cost"
    RANDOM_WALK = "random-walk"
    AREA = "area"
    RANDOM = "random"


#: the neighbourhood sizes the size roulette draws from (capped at the team size)
SIZES = (4, 8, 16, 32)

A = TypeVar("A")


class Adaptive(Generic[A]):
    """ALNS roulette over arms, :class:`Kind` by default (mutable, private to one solve)."""

    def __init__(
        self,
        rng: random.Random,
        gamma: float = 0.1,
        floor: float = 0.01,
        arms: Iterable[A] | None = None,
    ) -> None:
        self.rng, self.gamma, self.floor = rng, gamma, floor
        arms_ = list(arms) if arms is not None else list(Kind)
        self.weights: dict[A, float] = {k: 1.0 for k in arms_}  # type: ignore[misc]

    def choose(self) -> A:
        kinds = list(self.weights)
        return self.rng.choices(kinds, weights=[self.weights[k] for k in kinds])[0]

    def update(self, kind: A, reward: float) -> None:
        w = (1 - self.gamma) * self.weights[kind] + self.gamma * reward
        self.weights[kind] = max(w, self.floor)


def by_cost(delays: Sequence[int], size: int, rng: random.Random) -> set[int]:
    """``size`` robots drawn without replacement, proportionally to ``delays`` (+1)."""
    pool = list(range(len(delays)))
    out: set[int] = set()
    # weights shrink to a float: the leading tier decides, which is what matters here
    w = [float(d) + 1.0 for d in delays]
    while pool and len(out) < size:
        i = rng.choices(range(len(pool)), weights=[w[a] for a in pool])[0]
        out.add(pool.pop(i))
    return out


def by_random_walk(
    grid: Grid,
    paths: Sequence[Sequence[int]],
    delays: Sequence[int],
    size: int,
    tabu: set[int],
    rng: random.Random,
) -> set[int]:
    """MAPF-LNS agent-based neighbourhood around the most delayed non-tabu robot."""
    k = len(paths)
    cand = [a for a in range(k) if a not in tabu]
    if not cand:  # every robot was a seed lately: start the tabu list afresh
        tabu.clear()
        cand = list(range(k))
    seed = max(cand, key=lambda a: (delays[a], rng.random()))
    tabu.add(seed)
    at: dict[tuple[int, int], int] = {}
    parked: dict[int, tuple[int, int]] = {}  #: goal cell -> (arrival, robot)
    for a, p in enumerate(paths):
        for t, v in enumerate(p):
            at[(t, v)] = a
        parked[p[-1]] = (len(p) - 1, a)
    out = {seed}
    horizon = max(len(p) for p in paths)
    for _ in range(4 * size):
        if len(out) >= size:
            break
        p = paths[rng.choice(sorted(out))]
        t = rng.randrange(len(p))
        v = p[t]
        for _step in range(horizon):  # a walk in space-time from (v, t)
            nb = (*grid.neighbors[v], v)
            v = rng.choice(nb)
            t += 1
            hit = at.get((t, v))
            if hit is None and v in parked and t > parked[v][0]:
                hit = parked[v][1]
            if hit is not None and hit not in out:
                out.add(hit)
                break
    return out


def by_area(grid: Grid, paths: Sequence[Sequence[int]], size: int, rng: random.Random) -> set[int]:
    """MAPF-LNS map-based neighbourhood: robots visiting a region around an intersection."""
    visits: dict[int, set[int]] = {}
    for a, p in enumerate(paths):
        for v in p:
            visits.setdefault(v, set()).add(a)
    hubs = [v for v in visits if len(grid.neighbors[v]) >= 3] or list(visits)
    start = rng.choice(hubs)
    out: set[int] = set()
    frontier, seen = [start], {start}
    while frontier and len(out) < size:
        v = frontier.pop(0)
        for a in sorted(visits.get(v, ())):
            if len(out) < size:
                out.add(a)
        for u in grid.neighbors[v]:
            if u not in seen:
                seen.add(u)
                frontier.append(u)
    return out


def with_goal_crossers(
    hood: set[int],
    goals: Sequence[int],
    after: Sequence[int],
    who: dict[int, int],
    size: int,
    last: int,
    limit: int,
) -> set[int]:
    """``hood`` plus the robots that cross a released robot's goal late, up to ``limit``.

    ``who`` maps ``t * size + v`` to the robot at ``v`` at time ``t`` in the current plan,
    ``after[a]`` is robot ``a``'s solo arrival time and ``last`` the plan's last time step.
    A fixed robot on ``a``'s goal at ``t >= after[a]`` forbids ``a`` to park before
    ``t + 1``: LA* then expands all of space-time up to ``t`` (its static heuristic does
    not see the wait), and ``a`` cannot gain unless that robot moves too. Typically PIBT's
    push-offs: the robot that pushed ``a`` off its goal passes it again.

    >>> sorted(with_goal_crossers({0}, [5, 6], [1, 1], {0 * 9 + 5: 0, 2 * 9 + 5: 1}, 9, 3, 4))
    [0, 1]
    """
    out = set(hood)
    for a in sorted(hood):
        g = goals[a]
        for t in range(last, after[a] - 1, -1):
            if len(out) >= limit:
                return out
            b = who.get(t * size + g)
            if b is not None:
                out.add(b)
    return out


def by_random(k: int, size: int, rng: random.Random) -> set[int]:
    return set(rng.sample(range(k), min(size, k)))
