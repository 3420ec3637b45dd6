"""Speculative stage 2: while the last stage-1 teams travel and sense, solve stage 2 in the
solver pool for every context the round may collapse the belief to (under noise: decide
on, if every robot reads correctly), from the robots' planned final cells. On collapse, if
the robots are exactly there (same robots, same cells), that plan is dispatched at once;
otherwise stage 2 is solved afresh. A speculation is never retried and never fails the
mission; the true context is never known here."""

from __future__ import annotations

import asyncio
import time
from typing import Any

from planner.belief import Belief, update
from planner.errors import InvalidProblem
from planner.observation import bayes_update, team_likelihood, true_member
from service import missions_worker as mw
from service.missions.mission import MissionBase
from service.missions.state import Cell, Team
from service.pool import Overloaded, PoolClosed, WorkerCrashed, WorkerTimeout

#: (context, robots, their cells) -> the solve
SpecKey = tuple[str, tuple[str, ...], tuple[Cell, ...]]
#: a stage-2 result of :func:`service.missions_worker.navigation_plan` (plain data)
Result = dict[str, Any]
#: the statuses of a stage-2 result with a plan (``feasible``: an anytime planner's best
#: plan when its budget ended, not proved optimal)
SOLVED = ("optimal", "feasible")


class Speculation(MissionBase):
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.spec: dict[SpecKey, asyncio.Task[Result | None]] = {}
        self.spec_plan: int | None = None  #: the plan id they were started for

    def _collapsing_contexts(self, teams: list[Team]) -> list[str]:
        """The contexts this round's observations would end stage 1 on (:meth:`settled`),
        if every team senses as planned; most likely first. Under noise "as planned" is
        the most likely outcome: every robot reads the member true under the context."""
        b0 = self.b
        out: list[tuple[float, str]] = []
        for ci, c in enumerate(b0.contexts):
            if b0.probs[ci] <= 0:
                continue
            b = b0
            for t in teams:
                if not self.noisy and t.landmark in self.st.observed:
                    continue
                b = self._as_planned(b, t, c)
                if self.stop_rule(b):
                    break
            if self.stop_rule(b) and b.most_likely() == c:
                out.append((-b0.probs[ci], c))
        return [c for _, c in sorted(out)]

    def _as_planned(self, b: Belief, team: Team, context: str) -> Belief:
        """``b`` after ``team`` senses its landmark under ``context`` without error."""
        i = self.dom.landmark_index(team.landmark)
        if not self.noisy:
            return update(b, self.dom.observation(i, context))
        model = self.dom.observation_model(i)
        lm = self.dom.landmarks[i]
        reads = [true_member(model.members, context)] * max(len(team.robots), lm.team_size)
        try:
            return bayes_update(b, team_likelihood(model, reads), lm.name)
        except InvalidProblem:
            return b

    def _speculate(self, ids: list[str], paths: list[list[Cell]], teams: list[Team]) -> None:
        """Start the stage-2 solves for every context this round may collapse to."""
        self._drop_speculation("superseded by a new plan")
        contexts = self._collapsing_contexts(teams)
        if not contexts:
            return
        cells = tuple((int(p[-1][0]), int(p[-1][1])) for p in paths)
        goals = [self.goal(r) for r in ids]
        loop = asyncio.get_running_loop()
        for c in contexts:
            job = self._spec_job(c, list(cells), goals)
            self.spec[(c, tuple(ids), cells)] = loop.create_task(job, name=f"spec-{self.id}-{c}")
        self.spec_plan = self.st.plan_id
        self.emit(
            "speculation",
            {
                "plan_id": self.st.plan_id,
                "contexts": contexts,
                "robots": len(ids),
                "step": self.st.step,
            },
        )

    async def _spec_job(self, context: str, cells: list[Cell], goals: list[Cell]) -> Result | None:
        """One speculative solve; ``None`` when the pool refused it or the solve failed."""
        cfg = self.ctx.config
        t0 = time.monotonic()
        try:
            res: Result = await self.ctx.pool.run(
                mw.navigation_plan,
                self.dspec,
                context,
                cells,
                goals,
                cfg.time_limit,
                mw.MAX_EXPANSIONS,
                self.st.stage2,
                timeout=cfg.time_limit + cfg.grace,
            )
        except (Overloaded, WorkerCrashed, WorkerTimeout, PoolClosed):
            return None
        res["seconds"] = time.monotonic() - t0
        return res

    def _drop_speculation(self, reason: str) -> None:
        """Cancel every speculative solve left (a queued one leaves the pool's queue; a
        running one's worker is reclaimed and replaced, as for any cancelled job)."""
        if not self.spec:
            return
        pending = [t for t in self.spec.values() if not t.done()]
        for t in pending:
            t.cancel()
        contexts = sorted({k[0] for k in self.spec})
        self.spec.clear()
        self.emit(
            "speculation_dropped",
            {
                "plan_id": self.spec_plan,
                "contexts": contexts,
                "cancelled": len(pending),
                "reason": reason,
                "step": self.st.step,
            },
        )
        self.spec_plan = None

    def _spec_key(self, context: str, live: list[str]) -> SpecKey:
        return (context, tuple(live), tuple(self.cell(r) for r in live))

    def _spec_fits(self) -> bool:
        """The belief collapsed and a speculative solve fits the robots' real state."""
        if not self.spec or not self.settled():
            return False
        return self._spec_key(self.b.most_likely(), self.live()) in self.spec

    def _spec_mismatch(self, live: list[str]) -> str:
        """Why no speculative plan fits the robots' real state (for the event)."""
        ctx = self.st.inferred
        keys = [k for k in self.spec if k[0] == ctx]
        if not keys:
            return f"no speculative plan for {ctx}"
        _, ids, cells = keys[0]
        if tuple(live) != ids:
            gone = sorted(set(ids) - set(live))
            new = sorted(set(live) - set(ids))
            return (
                f"robots changed (gone: {', '.join(gone) or 'none'};"
                f" new: {', '.join(new) or 'none'})"
            )
        off = [
            f"{r} at {tuple(self.robots[r].cell or ())} not {c}"
            for r, c in zip(ids, cells, strict=True)
            if self.robots[r].cell != c
        ]
        return "robots not where predicted: " + "; ".join(off[:5])

    async def _take_speculation(self, live: list[str]) -> Result | None:
        """The speculative stage-2 plan of the inferred context when it fits, else ``None``
        (every speculation left is dropped, saying why)."""
        ctx = self.st.inferred
        assert ctx is not None
        task = self.spec.pop(self._spec_key(ctx, live), None)
        if task is None:
            self._drop_speculation(self._spec_mismatch(live))
            return None
        res = await task
        if res is not None and res["status"] in SOLVED:
            self.emit(
                "speculation_used",
                {"context": ctx, "solve_seconds": round(res["seconds"], 3), "step": self.st.step},
            )
            return res
        why = "no result" if res is None else res["status"]
        self.emit(
            "speculation_dropped",
            {
                "plan_id": None,
                "contexts": [ctx],
                "cancelled": 0,
                "reason": f"speculative solve gave {why}: solving again",
                "step": self.st.step,
            },
        )
        self._drop_speculation(f"the belief collapsed to {ctx}")
        return None

    async def _cancel_speculation(self) -> None:
        """At the controller's end: cancel and await every solve left (no event)."""
        tasks = [t for t in self.spec.values() if not t.done()]
        self.spec.clear()
        for t in tasks:
            t.cancel()
        for t in tasks:
            try:
                await t
            except (asyncio.CancelledError, Exception):  # noqa: PERF203
                pass
