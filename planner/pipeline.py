"""The two-stage pipeline: stage 1 (CIMOP, ARVI or SAIA), then LCBS to the goals.

Paper notation -> code
----------------------
* Stage 1, context inference: a :class:`planner.executor.Stage1Policy` run by
  :func:`planner.executor.run_inference` until ``H(b) = 0``; output ``c_hat`` (the
  inferred context) and its order ``Theta(c_hat)``.
* Stage 2, navigation: LCBS (:func:`planner.lcbs.lcbs`) from where the robots stand at the
  end of stage 1, to the robots' goals, under ``Theta(c_hat)``, with the domain's full
  cost layers; :func:`planner.executor.navigate`.
* Both stages plan on the most-likely-outcome determinisation; with ``slip > 0`` the
  executor simulates the true dynamics with the run's seed and replans the current stage
  after each deviation.

Guarantee
---------
The inferred context is the true one whenever stage 1 collapses the belief (status
``solved``); with ``slip = 0`` the stage-2 trajectories are exactly the first LCBS plan,
which is lexicographically optimal under ``Theta(c_hat)`` for the robots' stage-2 starts.
Every stage has a budget (:class:`planner.executor.Limits`); a budget hit is reported as
status ``timeout``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

from planner.algorithms import Stage1, Stage2Choice, make_policy
from planner.costs import Number
from planner.domain import Domain
from planner.errors import InvalidProblem
from planner.executor import (
    InferenceResult,
    InferenceStatus,
    Limits,
    NavigationResult,
    RunStatus,
    executable_stage2,
    navigate,
    run_inference,
)
from planner.grid import XY
from planner.problem import MapfProblem
from planner.result import Status

#: The stage-1 policies (the registry's :class:`planner.algorithms.Stage1`, old name).
Stage1Kind = Stage1


@dataclass(frozen=True)
class PipelineResult:
    status: RunStatus
    domain: str
    stage1: str
    true_context: str
    inferred_context: str
    order: tuple[str, ...]  #: objective names of the inferred context, highest first
    objectives: tuple[str, ...]
    inference: InferenceResult
    navigation: NavigationResult | None  #: ``None`` when stage 1 timed out
    stage2_problem: MapfProblem | None
    trajectories: tuple[tuple[XY, ...], ...]  #: both stages, one cell per time step
    total: tuple[Number, ...]  #: stage-2 cost vector in the domain's objective order
    stage1_seconds: float
    stage2_seconds: float
    seed: int
    slip: float
    domain_noisy: bool = False  #: some landmark reads with noise (stage 1 decides at 1 - delta)
    stage2: str = "lcbs"  #: the stage-2 planner's registry name

    @property
    def stage1_steps(self) -> int:
        return self.inference.steps

    def to_json(self) -> dict[str, Any]:
        inf = self.inference
        nav = self.navigation
        return {
            "status": self.status.value,
            "domain": self.domain,
            "stage1": self.stage1,
            "stage2": self.stage2,
            "robots": len(self.trajectories),
            "seed": self.seed,
            "slip": self.slip,
            "true_context": self.true_context,
            "inferred_context": self.inferred_context,
            "order": list(self.order),
            "objectives": list(self.objectives),
            "inference_status": inf.status.value,
            "entropy_trace": list(inf.entropy_trace),
            "cumulative_entropy": inf.cumulative_entropy,
            "collapse_step": inf.collapse_step,
            "observations": [
                {
                    "time": o.time,
                    "landmark": o.landmark,
                    "member": list(o.member),
                    **({"readings": list(o.readings)} if o.readings else {}),
                }
                for o in inf.observations
            ],
            "noisy": self.domain_noisy,
            "posterior": dict(zip(inf.belief.contexts, inf.belief.probs, strict=True)),
            "error_probability": inf.error_probability,
            "observations_taken": len(inf.observations),
            "shannon_trace": list(inf.shannon_trace),
            "stage1_steps": inf.steps,
            "stage_seconds": {"stage1": self.stage1_seconds, "stage2": self.stage2_seconds},
            "navigation_status": None if nav is None else nav.status.value,
            "replans": {"stage1": inf.replans, "stage2": 0 if nav is None else nav.replans},
            "total": list(self.total),
            "trajectories": [[list(c) for c in p] for p in self.trajectories],
        }


def run_pipeline(
    domain: Domain,
    true_context: str,
    *,
    stage1: Stage1Kind | str = Stage1Kind.CIMOP,
    robots: int | None = None,
    seed: int = 0,
    slip: float | None = None,
    limits: Limits | None = None,
    stage2: Stage2Choice | str = "lcbs",
) -> PipelineResult:
    """Stage 1 then stage 2 (``stage2``, LCBS by default) for the first ``robots`` robots."""
    lim = limits or Limits()
    stage2 = executable_stage2(stage2)  # refused before stage 1 runs, not after
    p = slip if slip is not None else domain.slip
    if not (0.0 <= p < 1.0):
        raise InvalidProblem(f"slip must be in [0, 1), got {p}")
    domain.order_of(true_context)
    starts, goals = domain.robots(robots)
    policy = make_policy(stage1, domain, len(starts))
    t0 = time.monotonic()
    inf = run_inference(domain, policy, true_context, starts, slip=p, seed=seed, limits=lim)
    t1 = time.monotonic() - t0
    here = tuple(tr[-1] for tr in inf.trajectories)
    nav: NavigationResult | None = None
    problem: MapfProblem | None = None
    t2 = 0.0
    total: tuple[Number, ...] = ()
    trajs = inf.trajectories
    if inf.status is InferenceStatus.TIMEOUT:
        status = RunStatus.TIMEOUT
    else:
        now = domain.at_step(inf.steps)  # stage 2 sees the fire as it stands (planner.fire)
        problem = MapfProblem(now.grid, now.costs, here, goals)
        t = time.monotonic()
        nav = navigate(
            now, inf.inferred_context, here, goals, slip=p, seed=seed, limits=lim, stage2=stage2
        )
        t2 = time.monotonic() - t
        if nav.status in (Status.OPTIMAL, Status.FEASIBLE):
            total = nav.total
            status = (
                RunStatus.SOLVED
                if inf.status in (InferenceStatus.COLLAPSED, InferenceStatus.DECIDED)
                else RunStatus.UNDETERMINED
            )
        elif nav.status is Status.INFEASIBLE:
            status = RunStatus.INFEASIBLE
        else:
            status = RunStatus.TIMEOUT
        joined = [a + b[1:] for a, b in zip(inf.trajectories, nav.trajectories, strict=True)]
        horizon = max(len(x) for x in joined)
        trajs = tuple(tuple(x) + (x[-1],) * (horizon - len(x)) for x in joined)
    return PipelineResult(
        status=status,
        domain=domain.name,
        stage1=policy.name,
        true_context=true_context,
        inferred_context=inf.inferred_context,
        order=domain.order_names(inf.inferred_context),
        objectives=domain.costs.names,
        inference=inf,
        navigation=nav,
        stage2_problem=problem,
        trajectories=trajs,
        total=total,
        stage1_seconds=t1,
        stage2_seconds=t2,
        seed=seed,
        slip=p,
        domain_noisy=domain.noisy,
        stage2=str(stage2),
    )
