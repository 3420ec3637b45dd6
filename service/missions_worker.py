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

#: the default LA*/CBS expansion budget of one planning step
MAX_EXPANSIONS = 2_000_000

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
    max_expansions: int = MAX_EXPANSIONS,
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


#: at most this many progress points per anytime solve (a mission keeps its events)
MAX_PROGRESS = 40
#: seconds between two progress points sent (the first plan's is always sent)
PROGRESS_INTERVAL = 0.2


class ProgressSender:
    """Progress of one anytime solve, for ``solve_stage2(progress=...)``: kept in
    :attr:`trace` and sent, one JSON datagram per point, to ``address`` (the mission's
    :func:`service.missions.progress.progress_channel`; ``None``: kept only).

    Throttled to one point per :data:`PROGRESS_INTERVAL` (the first always) and at most
    :data:`MAX_PROGRESS`; the socket is non-blocking and a point it cannot take is dropped,
    so the solve never waits for the event loop."""

    def __init__(self, address: str | None) -> None:
        import socket

        self.address = address
        self.trace: list[dict[str, Any]] = []
        self._last = float("-inf")
        self._sock: Any = None
        if address is not None and hasattr(socket, "AF_UNIX"):
            self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
            self._sock.setblocking(False)

    def __call__(self, p: Any) -> None:
        import json
        import time

        now = time.monotonic()
        if len(self.trace) >= MAX_PROGRESS or (self.trace and now - self._last < PROGRESS_INTERVAL):
            return
        pt = {
            "seconds": round(float(p.seconds), 4),
            "iteration": int(p.iteration),
            "kind": str(p.kind),
            "total": [float(v) for v in p.total],
            "lower_bound": [float(v) for v in p.lower_bound],
            "gap": [float(v) for v in p.gap],
        }
        self.trace.append(pt)
        self._last = now
        if self._sock is not None:
            try:
                self._sock.sendto(json.dumps(pt).encode(), self.address)
            except OSError:  # buffer full, or the listener is gone: the solve goes on
                pass

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None


def navigation_plan(
    domain_name: DomainSpec,
    context: str,
    positions: list[tuple[int, int]],
    goals: list[tuple[int, int]],
    time_limit: float,
    max_expansions: int = MAX_EXPANSIONS,
    stage2: str = "lcbs",
    progress: str | None = None,
) -> dict[str, Any]:
    """Stage 2: one plan from ``positions`` to ``goals`` under ``context``'s order, by the
    registry's ``stage2`` planner (:func:`planner.algorithms.solve_stage2`: validated).

    ``progress``: where an anytime solve sends its progress points (:class:`ProgressSender`);
    the points are also returned (``trace``), with ``total``, ``lower_bound`` and ``gap``
    (per objective, the objectives' own order)."""
    from planner.algorithms import solve_stage2
    from planner.executor import default_search_config
    from planner.problem import MapfProblem

    dom = _domain(domain_name)
    problem = MapfProblem(
        dom.grid,
        dom.costs,
        tuple((int(x), int(y)) for x, y in positions),
        tuple((int(x), int(y)) for x, y in goals),
    )
    sender = ProgressSender(progress)
    try:
        out = solve_stage2(
            problem,
            stage2,
            dom.order_of(context).ranks,
            time_limit=time_limit,
            max_expansions=max_expansions,
            config=default_search_config(),
            progress=sender,
        )
    finally:
        sender.close()
    res = out.result
    ok = res.solved and not out.violations
    lb = res.lower_bound
    return {
        "status": res.status.value if not out.violations else "invalid",
        "reason": res.reason.value,
        "algorithm": str(out.stage2),
        "paths": [[list(c) for c in p] for p in res.paths] if ok else [],
        "costs": [[float(v) for v in c] for c in res.costs] if ok else [],
        "total": [float(v) for v in res.total] if ok else [],
        "lower_bound": None if lb is None else [float(v) for v in lb],
        "gap": (
            None
            if lb is None or not ok
            else [float(a) - float(b) for a, b in zip(res.total, lb, strict=True)]
        ),
        "violations": [str(v) for v in out.violations],
        "trace": sender.trace,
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
