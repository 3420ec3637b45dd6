"""The world a simulated run stands on: its budgets, the motion model, staffed landmarks,
one joint move of all robots.

Paper notation -> code
----------------------
* World state ``s_t``: the robots' cells at time ``t`` (``positions``, in ``(x, y)``).
* Observation trigger: a landmark observes when *all* its slots are occupied, by any
  robots (:func:`observations_at`).
* Motion model ``T``: a planned move ``u -> v`` succeeds with probability ``1 - slip``; with
  probability ``slip`` it slips to one of the two cells beside ``u`` perpendicular to the
  move (uniformly, only if free and not taken by another robot in the same step),
  otherwise the robot stays at ``u`` (if that is free of others), otherwise the planned
  move happens. Waits never slip (:func:`slip_step`).
* Stage 1's moves: :func:`plan_moves` turns a policy's targets into one collision-free
  joint plan of *all* robots (CBS, unit costs: robots without a target hold their cells,
  moving aside only when needed).

Guarantee
---------
:func:`slip_step` keeps every joint step collision-free (no vertex or swap conflict) when
the planned step is; :func:`plan_moves` is bounded by its deadline and expansion budget.
Used by :mod:`planner.inference` (stage 1) and :mod:`planner.executor` (stage 2).
"""

from __future__ import annotations

import random
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from planner.costs import CostModel
from planner.domain import Domain
from planner.errors import InvalidProblem
from planner.grid import XY, Grid
from planner.lcbs import LcbsConfig, cbs
from planner.problem import MapfProblem
from planner.result import PlanResult


def default_search_config() -> LcbsConfig:
    """CBS/LCBS settings for both stages: merge a pair after 5 splits.

    Measured on the built-in domains: with threshold 24 some stage-1 group plans
    (forestfire, 10 robots) and stage-2 replans (salp, 5 robots) ran into their deadline,
    while with 3 they finished in under 2 s; 5 solved 35-robot salp stage 2 where 3 did
    not (strong-current, seed 0). The threshold only affects speed: LCBS is
    lexicographically optimal for any threshold.
    """
    return LcbsConfig(merge_threshold=5)


@dataclass(frozen=True)
class Limits:
    """Budgets of a run (seconds are wall-clock over the whole stage)."""

    stage1_seconds: float = 60.0
    stage2_seconds: float = 60.0
    max_expansions: int = 2_000_000  #: per search
    max_rounds: int = 200
    max_steps: int = 2_000
    max_replans: int = 500
    #: noisy landmarks: stage 1 stops once the most probable context reaches ``1 - delta``
    delta: float = 0.01
    search: LcbsConfig = field(default_factory=default_search_config)


def observations_at(domain: Domain, positions: Sequence[XY]) -> list[int]:
    """Landmarks whose slots are all occupied by ``positions``."""
    occ = set(positions)
    return [
        i
        for i, lm in enumerate(domain.landmarks)
        if lm.team_size <= len(positions) and all(s in occ for s in lm.slots)
    ]


def slip_step(
    grid: Grid,
    current: Sequence[XY],
    intended: Sequence[XY],
    slip: float,
    rng: random.Random,
) -> tuple[XY, ...]:
    """One stochastic joint step (see the module docstring); collision-free if the plan is."""
    n = len(current)
    nxt = list(intended)
    if slip <= 0.0:
        return tuple(nxt)
    for i in range(n):
        u, v = current[i], intended[i]
        if u == v or rng.random() >= slip:
            continue
        dx, dy = v[0] - u[0], v[1] - u[1]
        side = [(u[0] + dy, u[1] + dx), (u[0] - dy, u[1] - dx)]
        rng.shuffle(side)
        for c in [*side, u]:
            if c != u and not grid.is_free(c):
                continue
            if _free_for(i, c, current, nxt):
                nxt[i] = c
                break
    return tuple(nxt)


def _free_for(i: int, c: XY, current: Sequence[XY], nxt: Sequence[XY]) -> bool:
    for j in range(len(current)):
        if j == i:
            continue
        if nxt[j] == c:
            return False
        if current[j] == c and nxt[j] == current[i]:
            return False  # swap
    return True


def _bfs_free(grid: Grid, start: XY, banned: set[XY]) -> XY:
    """Nearest free cell to ``start`` not in ``banned`` (``start`` itself if allowed)."""
    s = grid.cell(start)
    seen = {s}
    q = deque([s])
    while q:
        c = q.popleft()
        xy = grid.xy(c)
        if xy not in banned:
            return xy
        for nb in grid.neighbors[c]:
            if nb not in seen:
                seen.add(nb)
                q.append(nb)
    raise InvalidProblem("no free cell left to hold a robot")


def plan_moves(
    domain: Domain,
    unit: CostModel,
    positions: Sequence[XY],
    targets: Mapping[int, XY],
    *,
    time_limit: float,
    max_expansions: int,
    config: LcbsConfig | None = None,
) -> PlanResult:
    """One CBS plan of all robots: targeted robots to their cells, the others hold.

    A robot without a target whose cell is a target moves to the nearest cell that is
    neither a target nor any robot's cell.
    """
    n = len(positions)
    goals: list[XY] = list(positions)
    taken = set(targets.values())
    if len(taken) != len(targets):
        raise InvalidProblem("two robots were given the same target cell")
    for i, t in targets.items():
        goals[i] = t
    banned = taken | set(positions)
    for i in range(n):
        if i not in targets and positions[i] in taken:
            g = _bfs_free(domain.grid, positions[i], banned)
            goals[i] = g
            banned.add(g)
    problem = MapfProblem(domain.grid, unit, tuple(positions), tuple(goals))
    return cbs(
        problem,
        time_limit=max(time_limit, 0.0),
        max_expansions=max_expansions,
        config=config or default_search_config(),
    )


def pad_paths(paths: Sequence[Sequence[XY]]) -> list[list[XY]]:
    """Every path held at its last cell up to the longest one's length (one joint step per
    index; a robot parks at its goal)."""
    horizon = max(len(p) for p in paths)
    return [list(p) + [p[-1]] * (horizon - len(p)) for p in paths]
