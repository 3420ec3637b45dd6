"""Planning steps of live missions; they run in the solver processes (``spawn``).

Arguments and results are plain data (picklable); the planner is imported lazily, once per
worker (the pool's warm-up already imported it).
"""

from __future__ import annotations

import functools
import random
from typing import Any

#: a mission's domain as the workers get it: a built-in name, or ``(digest, JSON text)`` of
#: an inline ``mrcussp-domain`` document (parsed once per worker, cached by its digest)
DomainSpec = str | tuple[str, str]

_INLINE: dict[str, Any] = {}


@functools.cache
def _builtin(name: str) -> Any:
    from planner.builtin import resolve_domain

    return resolve_domain(name)


def _domain(spec: DomainSpec) -> Any:
    if isinstance(spec, str):
        return _builtin(spec)
    digest, text = spec
    dom = _INLINE.get(digest)
    if dom is None:
        import json

        from planner.domain import parse_domain

        dom = parse_domain(json.loads(text), allow_files=False)
        if len(_INLINE) >= 16:
            _INLINE.pop(next(iter(_INLINE)))
        _INLINE[digest] = dom
    return dom


def inference_round(
    domain_name: DomainSpec,
    algorithm: str,
    positions: list[tuple[int, int]],
    probs: list[float],
    observed: list[str],
    failed: list[str],
    round_no: int,
    time_limit: float,
    accuracy: float | None = None,
    max_expansions: int = 2_000_000,
) -> dict[str, Any]:
    """The next stage-1 round for the robots at ``positions`` (the live ones, in order).

    ``accuracy``: the mission's (:meth:`planner.domain.Domain.with_accuracy`; the policies
    then rank landmarks under noise). A noisy mission passes no ``observed`` landmarks: a
    second reading is new evidence.

    Returns ``{"status": "plan", "targets", "landmarks", "paths", "failed"}``, or
    ``{"status": "none", "failed"}`` when the policy has nothing useful to do, or
    ``{"status": "timeout"}``.
    """
    import time

    from planner.algorithms import make_policy
    from planner.belief import Belief
    from planner.costs import CostModel
    from planner.executor import InferenceState, default_search_config, plan_moves
    from planner.result import Status

    dom = _domain(domain_name).with_accuracy(accuracy)
    pos = tuple((int(x), int(y)) for x, y in positions)
    policy = make_policy(algorithm, dom, len(pos))
    belief = Belief(dom.context_names, tuple(probs))
    obs_idx = frozenset(dom.landmark_index(n) for n in observed)
    fail_idx = {dom.landmark_index(n) for n in failed}
    unit = CostModel.unit(dom.grid)
    rng = random.Random(round_no * 2 + 1)
    deadline = time.monotonic() + time_limit
    while True:
        state = InferenceState(
            dom,
            belief,
            pos,
            round_no,
            tuple(0 for _ in dom.landmarks),
            frozenset(fail_idx),
            obs_idx,
        )
        tg = policy.targets(state, rng)
        names = sorted(dom.landmarks[i].name for i in fail_idx)
        if tg is None:
            return {"status": "none", "failed": names}
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return {"status": "timeout", "failed": names}
        res = plan_moves(
            dom,
            unit,
            pos,
            tg.cells,
            time_limit=remaining,
            max_expansions=max_expansions,
            config=default_search_config(),
        )
        if res.status is Status.TIMEOUT:
            return {"status": "timeout", "failed": names}
        if res.status is Status.INFEASIBLE:
            fail_idx.update(tg.landmarks)
            continue
        teams = []
        for i in tg.landmarks:
            lm = dom.landmarks[i]
            members = [r for r, c in tg.cells.items() if c in lm.slots]
            teams.append(
                {
                    "landmark": lm.name,
                    "robots": sorted(members),
                    "slots": {str(r): lm.slots.index(tg.cells[r]) for r in members},
                }
            )
        return {
            "status": "plan",
            "teams": teams,
            "paths": [[list(c) for c in p] for p in res.paths],
            "failed": sorted(dom.landmarks[i].name for i in fail_idx),
        }


def navigation_plan(
    domain_name: DomainSpec,
    context: str,
    positions: list[tuple[int, int]],
    goals: list[tuple[int, int]],
    time_limit: float,
    max_expansions: int = 2_000_000,
) -> dict[str, Any]:
    """Stage 2: one LCBS plan from ``positions`` to ``goals`` under ``context``'s order."""
    from planner.executor import default_search_config
    from planner.lcbs import lcbs
    from planner.problem import MapfProblem

    dom = _domain(domain_name)
    problem = MapfProblem(
        dom.grid,
        dom.costs,
        tuple((int(x), int(y)) for x, y in positions),
        tuple((int(x), int(y)) for x, y in goals),
    )
    res = lcbs(
        problem,
        dom.order_of(context).ranks,
        time_limit=time_limit,
        max_expansions=max_expansions,
        config=default_search_config(),
    )
    return {
        "status": res.status.value,
        "paths": [[list(c) for c in p] for p in res.paths] if res.solved else [],
        "costs": [[float(v) for v in c] for c in res.costs] if res.solved else [],
    }


def path_costs(
    domain_name: DomainSpec, path: list[tuple[int, int]], goal: tuple[int, int]
) -> list[int | float]:
    """Cost vector of an executed path up to its final arrival at ``goal``."""
    from planner.problem import MapfProblem
    from planner.validate import recompute_costs

    dom = _domain(domain_name)
    cells = [(int(x), int(y)) for x, y in path]
    if not cells:
        return list(dom.costs.to_units((0,) * dom.costs.n))
    end = len(cells) - 1
    g = (int(goal[0]), int(goal[1]))
    while end > 0 and cells[end] == g and cells[end - 1] == g:
        end -= 1
    problem = MapfProblem(dom.grid, dom.costs, (cells[0],), (g,))
    return list(recompute_costs(problem, cells[: end + 1]))  # one number type per objective
