"""Simulated execution of both stages: observations, slip, deviation detection, replanning.

Paper notation -> code
----------------------
* World state ``s_t``: the robots' cells at time ``t`` (``positions``, in ``(x, y)``).
* Observation: at each time step, every landmark whose slots are *all* occupied (by any
  robots) yields its joint observation under the true context ``c*``
  (:func:`observations_at`); the belief is updated with Eq. 1 (:func:`planner.belief.update`).
  An observation is recorded when a landmark's slots become occupied (occupation that
  continues yields the same member and changes nothing).
* Motion model ``T``: a planned move ``u -> v`` succeeds with probability ``1 - slip``; with
  probability ``slip`` it slips to one of the two cells beside ``u`` perpendicular to the
  move (uniformly, only if free and not taken by another robot in the same step),
  otherwise the robot stays at ``u`` (if that is free of others), otherwise the planned
  move happens. Waits never slip. :func:`slip_step` keeps every joint step collision-free
  (no vertex or swap conflict).
* Noisy landmarks (:mod:`planner.observation`): each robot of the team in place reads a
  member drawn from ``P(omega | c*)`` with the run's seed; the team's readings combine as
  the product of their likelihoods (:func:`planner.observation.team_likelihood`) and the
  belief is updated by Bayes' rule. A team already in place when its landmark is targeted
  again holds one step and reads again. Stage 1 then stops when the most probable context
  reaches ``1 - delta`` (:attr:`Limits.delta`) instead of at ``H(b) = 0``. With every
  landmark noise-free none of this runs: the run is the paper's, step for step.
* Planning uses the most-likely-outcome determinisation (the plans assume every move
  succeeds); the executor compares each realised step with the plan and replans the
  current stage from where the robots stand as soon as they differ.

Stage 1 is driven by a :class:`Stage1Policy` (CIMOP, ARVI or SAIA), which maps the
current belief and positions to target cells for some robots; :func:`plan_moves` turns the
targets into one collision-free joint plan of *all* robots (CBS, unit costs: robots
without a target hold their cells, moving aside only when needed). Because a robot parks
at its target at its final arrival and stays, a team whose targets are a landmark's slots
is in place at one time step, ``max`` of its arrival times. Stage 2 is LCBS from where the
robots stand to their goals under the inferred context's order.

Guarantee
---------
Every run ends: each search has a deadline and an expansion budget, stage 1 stops after
``max_rounds`` planning rounds or ``max_steps`` time steps, and stage 2 after
``max_replans`` replans; hitting any limit is reported as a status, never a hang. The
simulation is deterministic given the seed. The executed trajectories are collision-free
(every joint step of a plan is, and :func:`slip_step` preserves it).
"""

from __future__ import annotations

import random
import time
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import Enum
from typing import Protocol

from planner.belief import Belief, entropy, update
from planner.costs import CostModel, Number
from planner.domain import Domain
from planner.errors import InvalidProblem
from planner.grid import XY, Grid
from planner.lcbs import LcbsConfig, cbs, lcbs
from planner.observation import bayes_update, shannon_entropy, stage1_done, team_likelihood
from planner.problem import MapfProblem
from planner.result import PlanResult, Status
from planner.validate import recompute_quantised


class InferenceStatus(str, Enum):
    COLLAPSED = "collapsed"  #: H(b) = 0: the belief names one context
    DECIDED = "decided"  #: noisy landmarks: the most probable context reached 1 - delta
    UNDETERMINED = "undetermined"  #: no informative landmark left, or a round/step limit
    TIMEOUT = "timeout"  #: a search hit its deadline or expansion budget


class RunStatus(str, Enum):
    SOLVED = "solved"  #: belief collapsed and every robot reached its goal
    UNDETERMINED = "undetermined"  #: goals reached, but under the most likely context only
    TIMEOUT = "timeout"
    INFEASIBLE = "infeasible"


@dataclass(frozen=True)
class Observation:
    time: int
    landmark: str
    member: tuple[str, ...]  #: contexts of the observed member, in domain order
    #: noisy landmarks: each team robot's reading (member index); ``member`` is then the
    #: most frequent reading (ties: first); empty for the paper's exact observations
    readings: tuple[int, ...] = ()


@dataclass(frozen=True)
class Targets:
    """What a stage-1 policy asks for: target cells of some robots, and why."""

    cells: Mapping[int, XY]  #: robot index -> target cell
    landmarks: tuple[int, ...]  #: landmarks the targets serve (marked failed if unplannable)


@dataclass(frozen=True)
class InferenceState:
    """What a stage-1 policy sees when it chooses targets."""

    domain: Domain
    belief: Belief
    positions: tuple[XY, ...]
    round: int
    attempts: tuple[int, ...]  #: per landmark, how many rounds targeted it
    failed: frozenset[int]  #: landmarks whose targets could not be planned
    observed: frozenset[int] = frozenset()  #: landmarks already observed (same result again)


class Stage1Policy(Protocol):
    name: str

    def targets(self, state: InferenceState, rng: random.Random) -> Targets | None:
        """Targets for this round, or ``None`` when the policy has nothing useful to do."""
        ...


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


@dataclass(frozen=True)
class InferenceResult:
    status: InferenceStatus
    policy: str
    belief: Belief
    inferred_context: str  #: the collapsed context, else the most likely one
    trajectories: tuple[tuple[XY, ...], ...]  #: per robot, one cell per time step
    entropy_trace: tuple[int, ...]  #: H(b_t) after the observations of time t
    observations: tuple[Observation, ...]
    rounds: int
    replans: int  #: rounds started because execution deviated from the plan
    seconds: float
    #: Shannon entropy (bits) of ``b_t`` per time step, beside the paper's count entropy
    shannon_trace: tuple[float, ...] = ()

    @property
    def error_probability(self) -> float:
        """Probability that :attr:`inferred_context` is wrong under the final belief."""
        return 1.0 - self.belief.prob(self.inferred_context)

    @property
    def cumulative_entropy(self) -> int:
        return sum(self.entropy_trace)

    @property
    def steps(self) -> int:
        return len(self.entropy_trace) - 1

    @property
    def collapse_step(self) -> int | None:
        """First time step with ``H = 0`` (``None`` if never)."""
        for t, h in enumerate(self.entropy_trace):
            if h == 0:
                return t
        return None


@dataclass(frozen=True)
class NavigationResult:
    status: Status  #: ``optimal`` when every robot reached its goal
    trajectories: tuple[tuple[XY, ...], ...]
    total: tuple[Number, ...]  #: executed cost vector (objective order), to final arrival
    first_plan: PlanResult | None  #: the first LCBS plan (what a deterministic run executes)
    replans: int
    seconds: float


# -- world ----------------------------------------------------------------------------------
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


def _pad(paths: Sequence[Sequence[XY]]) -> list[list[XY]]:
    horizon = max(len(p) for p in paths)
    return [list(p) + [p[-1]] * (horizon - len(p)) for p in paths]


# -- stage 1 --------------------------------------------------------------------------------
def run_inference(
    domain: Domain,
    policy: Stage1Policy,
    true_context: str,
    starts: Sequence[XY],
    *,
    slip: float = 0.0,
    seed: int = 0,
    limits: Limits | None = None,
) -> InferenceResult:
    """Stage 1 until ``H(b) = 0`` (or a limit): plan targets, execute, observe, repeat."""
    lim = limits or Limits()
    t0 = time.monotonic()
    domain.order_of(true_context)
    prior = domain.prior
    if prior.prob(true_context) <= 0.0:
        raise InvalidProblem(f"the prior gives the true context {true_context!r} probability 0")
    rng_policy = random.Random(seed * 2 + 1)
    rng_slip = random.Random(seed * 2 + 2)
    unit = CostModel.unit(domain.grid)
    positions = tuple((int(x), int(y)) for x, y in starts)
    n = len(positions)
    trajs: list[list[XY]] = [[p] for p in positions]
    belief = prior
    obs_log: list[Observation] = []
    occupied: set[int] = set()
    noisy = domain.noisy
    rng_obs = random.Random(f"observations/{seed}")  # a stream of its own: others unchanged
    reread: set[int] = set()  #: noisy: targeted again with its team already in place

    def finished() -> bool:
        return stage1_done(belief, lim.delta, noisy)

    def sense(t: int) -> bool:
        nonlocal belief, occupied
        now = set(observations_at(domain, positions))
        changed = False
        for i in sorted((now - occupied) | (reread & now)):
            lm = domain.landmarks[i]
            model = domain.observation_model(i)
            if model.noise_free:
                member = domain.observation(i, true_context)
                readings: tuple[int, ...] = ()
                nb = update(belief, member)
            else:
                # every robot of the team reads; the readings' likelihoods multiply
                readings = tuple(model.sample(true_context, rng_obs) for _ in lm.slots)
                modal = max(range(len(model.members)), key=lambda j: (readings.count(j), -j))
                member = model.members[modal]
                nb = bayes_update(belief, team_likelihood(model, readings), lm.name)
            obs_log.append(
                Observation(
                    t, lm.name, tuple(c for c in domain.context_names if c in member), readings
                )
            )
            changed = changed or nb.probs != belief.probs
            belief = nb
        reread.clear()
        occupied = now
        return changed

    sense(0)
    trace = [entropy(belief)]
    htrace = [shannon_entropy(belief)]
    attempts = [0] * len(domain.landmarks)
    failed: set[int] = set()
    rounds = replans = 0
    status = InferenceStatus.COLLAPSED
    while not finished():
        if rounds >= lim.max_rounds or len(trace) > lim.max_steps:
            status = InferenceStatus.UNDETERMINED
            break
        state = InferenceState(
            domain,
            belief,
            positions,
            rounds,
            tuple(attempts),
            frozenset(failed),
            # noisy readings may differ on a second visit: nothing counts as seen for good
            frozenset() if noisy else frozenset(domain.landmark_index(o.landmark) for o in obs_log),
        )
        tg = policy.targets(state, rng_policy)
        if tg is None:
            status = InferenceStatus.UNDETERMINED
            break
        rounds += 1
        for i in tg.landmarks:
            attempts[i] += 1
        remaining = lim.stage1_seconds - (time.monotonic() - t0)
        if remaining <= 0:
            status = InferenceStatus.TIMEOUT
            break
        res = plan_moves(
            domain,
            unit,
            positions,
            tg.cells,
            time_limit=remaining,
            max_expansions=lim.max_expansions,
            config=lim.search,
        )
        if res.status is Status.TIMEOUT:
            status = InferenceStatus.TIMEOUT
            break
        if res.status is Status.INFEASIBLE:
            failed.update(tg.landmarks)
            continue
        plan = _pad(res.paths)
        if noisy:
            reread.update(i for i in tg.landmarks if i in occupied)
            if len(plan[0]) == 1:  # every team already in place: hold one step, read again
                plan = [p + [p[-1]] for p in plan]
        for t in range(1, len(plan[0])):
            intended = tuple(p[t] for p in plan)
            positions = slip_step(domain.grid, positions, intended, slip, rng_slip)
            for r in range(n):
                trajs[r].append(positions[r])
            changed = sense(len(trace))
            trace.append(entropy(belief))
            htrace.append(shannon_entropy(belief))
            if changed:
                break
            if positions != intended:
                replans += 1
                break
            if len(trace) > lim.max_steps:
                break
    if status is InferenceStatus.COLLAPSED and entropy(belief) > 0:
        status = InferenceStatus.DECIDED
    return InferenceResult(
        status=status,
        policy=policy.name,
        belief=belief,
        inferred_context=belief.most_likely(),
        trajectories=tuple(tuple(p) for p in trajs),
        entropy_trace=tuple(trace),
        observations=tuple(obs_log),
        rounds=rounds,
        replans=replans,
        seconds=time.monotonic() - t0,
        shannon_trace=tuple(htrace),
    )


# -- stage 2 --------------------------------------------------------------------------------
def navigate(
    domain: Domain,
    context: str,
    starts: Sequence[XY],
    goals: Sequence[XY],
    *,
    slip: float = 0.0,
    seed: int = 0,
    limits: Limits | None = None,
) -> NavigationResult:
    """Stage 2: LCBS to the goals under ``context``'s order; replan after every deviation."""
    lim = limits or Limits()
    t0 = time.monotonic()
    order = domain.order_of(context)
    rng = random.Random(seed * 2 + 3)
    positions = tuple((int(x), int(y)) for x, y in starts)
    goals_t = tuple((int(x), int(y)) for x, y in goals)
    n = len(positions)
    trajs: list[list[XY]] = [[p] for p in positions]
    first: PlanResult | None = None
    replans = 0
    status = Status.OPTIMAL
    while True:
        remaining = lim.stage2_seconds - (time.monotonic() - t0)
        if remaining <= 0:
            status = Status.TIMEOUT
            break
        problem = MapfProblem(domain.grid, domain.costs, positions, goals_t)
        res = lcbs(
            problem,
            order.ranks,
            time_limit=remaining,
            max_expansions=lim.max_expansions,
            config=lim.search,
        )
        if first is None:
            first = res
        if not res.solved:
            status = res.status
            break
        plan = _pad(res.paths)
        deviated = False
        for t in range(1, len(plan[0])):
            intended = tuple(p[t] for p in plan)
            positions = slip_step(domain.grid, positions, intended, slip, rng)
            for r in range(n):
                trajs[r].append(positions[r])
            if positions != intended:
                deviated = True
                break
        if not deviated:
            break
        replans += 1
        if replans > lim.max_replans:
            status = Status.TIMEOUT
            break
    total = executed_cost(domain, trajs, goals_t)
    return NavigationResult(
        status=status,
        trajectories=tuple(tuple(p) for p in trajs),
        total=total,
        first_plan=first,
        replans=replans,
        seconds=time.monotonic() - t0,
    )


def executed_cost(
    domain: Domain, trajectories: Sequence[Sequence[XY]], goals: Sequence[XY]
) -> tuple[Number, ...]:
    """Summed cost vector of executed trajectories, each up to its final arrival at its goal.

    A robot not at its goal at the end is charged its whole trajectory.
    """
    starts = tuple(p[0] for p in trajectories)
    problem = MapfProblem(domain.grid, domain.costs, starts, tuple(goals))
    total = [0] * domain.costs.n
    for p, g in zip(trajectories, goals, strict=True):
        end = len(p) - 1
        while end > 0 and p[end] == g and p[end - 1] == g:
            end -= 1
        for i, v in enumerate(recompute_quantised(problem, p[: end + 1])):
            total[i] += v  # whole quanta: the sum is exact (planner.costs)
    return domain.costs.to_units(total)
