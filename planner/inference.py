"""Stage 1 executed: a policy's targets, the moves, the observations, until the belief
collapses.

Paper notation -> code
----------------------
* Observation: at each time step, every landmark whose slots are *all* occupied yields
  its joint observation under the true context ``c*``
  (:func:`planner.world.observations_at`); the belief is updated with Eq. 1
  (:func:`planner.belief.update`). An observation is recorded when a landmark's slots
  become occupied (occupation that continues yields the same member and changes nothing).
* Noisy landmarks (:mod:`planner.observation`): each robot of the team in place reads a
  member drawn from ``P(omega | c*)`` with the run's seed; the team's readings combine as
  the product of their likelihoods (:func:`planner.observation.team_likelihood`) and the
  belief is updated by Bayes' rule. A team already in place when its landmark is targeted
  again holds one step and reads again. Stage 1 then stops when the most probable context
  reaches ``1 - delta`` (:attr:`planner.world.Limits.delta`) instead of at ``H(b) = 0``.
  With every landmark noise-free none of this runs: the run is the paper's, step for step.

A :class:`Stage1Policy` (CIMOP, ARVI or SAIA) maps the current belief and positions to
target cells for some robots; :func:`planner.world.plan_moves` turns them into one joint
plan. Because a robot parks at its target at its final arrival and stays, a team whose
targets are a landmark's slots is in place at one time step, ``max`` of its arrival
times. The plans assume every move succeeds; :func:`run_inference` compares each realised
step with the plan and plans the next round from where the robots stand as soon as they
differ.

Guarantee
---------
:func:`run_inference` ends: each plan has a deadline and an expansion budget, and it stops
after ``max_rounds`` planning rounds or ``max_steps`` time steps, reporting which as its
status. It is deterministic given the seed.
"""

from __future__ import annotations

import random
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Protocol

from planner.belief import Belief, entropy, update
from planner.costs import CostModel
from planner.domain import Domain
from planner.errors import InvalidProblem
from planner.grid import XY
from planner.observation import bayes_update, shannon_entropy, stage1_done, team_likelihood
from planner.result import Status
from planner.world import Limits, observations_at, pad_paths, plan_moves, slip_step


class InferenceStatus(str, Enum):
    COLLAPSED = "collapsed"  #: H(b) = 0: the belief names one context
    DECIDED = "decided"  #: noisy landmarks: the most probable context reached 1 - delta
    UNDETERMINED = "undetermined"  #: no informative landmark left, or a round/step limit
    TIMEOUT = "timeout"  #: a search hit its deadline or expansion budget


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
        plan = pad_paths(res.paths)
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
