"""The mission controller: one asyncio task per mission (:meth:`Mission.run`), a loop of
rounds (docs/missions.md):

1. **Plan** in the solver pool, never in the event loop. Stage 1: the policy's teams and
   one collision-free joint plan of the live robots to their slots
   (:func:`service.missions_worker.inference_round`). Stage 2, once the belief collapsed:
   LCBS from where the robots stand to their goals under the inferred context's order
   (speculatively solved ahead: :mod:`service.missions.speculation`). Stage 1 ends when
   the belief collapses, or on a noisy domain when the most probable context reaches
   ``1 - delta`` (:meth:`~service.missions.mission.MissionBase.settled`).
2. **Dispatch**, 3. **Wait**, 4. **Sense**: :mod:`service.missions.execution`.

A robot whose liveliness token disappears (killed, or hung past its lease) or that makes no
progress in time is *lost*: the next round plans for the others; only its liveliness token
coming back re-admits it. The mission ends ``completed`` (belief collapsed, every live robot
at its goal), ``undetermined`` (goals reached under the most likely context: no informative
landmark could be staffed or reached), ``failed`` (with a detail naming what is missing) or
``cancelled``. The true context never reaches this module: only observations do. Every
decision point rewrites the mission's record; a restart resumes from it.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from typing import Any

from planner.belief import entropy_reduction
from planner.observation import expected_information_gain
from schemas.messages import Phase
from schemas.missions import TERMINAL, MissionStatus, MissionStatusMessage, mission_key
from service import missions_worker as mw
from service.missions.execution import Execution
from service.missions.mission import MissionError, log
from service.missions.progress import Point, progress_channel
from service.missions.speculation import SOLVED, Result
from service.missions.state import Team
from service.pool import Overloaded, PoolClosed, WorkerCrashed, WorkerTimeout

EPS = 1e-9
MAX_ROUNDS = 100
MAX_REPLANS = 200


def stage2_summary(res: Result) -> dict[str, Any]:
    """What the ``plan`` event says of the stage-2 solve: the planner, its status and stop
    reason, the plan's total, the certified lower bound and the gap per objective (the
    objectives' own order; ``None`` where the planner reports no bound)."""
    return {k: res.get(k) for k in ("algorithm", "status", "reason", "total", "lower_bound", "gap")}


class Mission(Execution):
    async def run(self) -> None:
        try:
            await self._run()
        except asyncio.CancelledError:
            raise
        except PoolClosed:
            return  # shutting down: the mission resumes at the next start
        except WorkerTimeout:
            await self._set_status(MissionStatus.FAILED, "planning overran its time limit")
        except MissionError as exc:
            await self._set_status(MissionStatus.FAILED, str(exc))
        except Exception as exc:
            log.exception("mission crashed", extra={"mission": self.id})
            await self._set_status(MissionStatus.FAILED, f"internal error: {exc}")
        finally:
            await self._cancel_speculation()

    async def _set_status(self, status: MissionStatus, detail: str | None = None) -> None:
        st = self.st
        st.status, st.detail = status, detail
        if status in TERMINAL:
            st.phase = Phase.DONE
        # the event is queued before the save, which writes it in the same transaction; in
        # memory it appears with the new status, never after it
        self.emit("status", {"status": status.value, "detail": detail, "step": st.step})
        await self.persist()
        self._announce()
        log.info("mission status", extra={"mission": self.id, "status": status, "detail": detail})

    def _all_ready(self) -> bool:
        return all(self.stationary(r) for r in self.st.robots if r not in self.st.lost)

    def _announce(self) -> None:
        st = self.st
        msg = MissionStatusMessage(
            mission=self.id, stamp=time.time(), status=st.status, detail=st.detail
        )
        self.ctx.hub.put(mission_key(self.id, "status"), msg.model_dump_json())

    async def _plan_job(self, fn: Callable[..., Any], *args: Any) -> Any:
        cfg = self.ctx.config
        for _ in range(600):
            try:
                return await self.ctx.pool.run(fn, *args, timeout=cfg.time_limit + cfg.grace)
            except (Overloaded, WorkerCrashed):
                await asyncio.sleep(0.5)
        raise MissionError("the solver pool stayed overloaded")

    async def _run(self) -> None:
        st = self.st
        if st.status == MissionStatus.PENDING:
            await self._set_status(MissionStatus.RUNNING)
        else:
            self.emit("resumed", {"phase": st.phase.value, "plan_id": st.plan_id, "step": st.step})
        deadline = time.monotonic() + self.ctx.config.start_timeout
        while not (ok := self._all_ready()) and time.monotonic() < deadline:
            self._announce()  # agents connecting later hear that the mission exists
            await self._wait_until(self._all_ready, min(1.0, deadline - time.monotonic()))
        if not ok:
            for r in st.robots:
                if r not in st.lost and not self.stationary(r):
                    self._lose(
                        r, "never connected" if not self.robots[r].alive else "did not report"
                    )
        if st.phase == Phase.WAITING:
            st.phase = Phase.INFERENCE
        if st.current is not None:
            await self._finish_plan()
        while st.status not in TERMINAL:
            await self._round()

    async def _round(self) -> None:
        live = self.live()
        if not live:
            lost = ", ".join(self.st.lost) or "none"
            raise MissionError(f"no robot left (lost: {lost})")
        if self.st.phase == Phase.INFERENCE:
            await self._inference_round(live)
        else:
            await self._execution_round(live)

    async def _inference_round(self, live: list[str]) -> None:
        st = self.st
        if self.settled():
            self._collapse()
            if not self._spec_fits():
                await self.persist()
                return
            await self._round()  # stage 2 at once; its dispatch persists the collapse
            return
        if st.rounds >= MAX_ROUNDS:
            self._to_stage2_undetermined("round limit reached")
            return
        st.rounds += 1
        res = await self._plan_job(
            mw.inference_round,
            self.dspec,
            st.algorithm,
            [self.cell(r) for r in live],
            list(st.belief),
            [] if self.noisy else list(st.observed),  # noisy: a landmark may be read again
            list(st.failed),
            st.rounds,
            self.ctx.config.time_limit,
            st.accuracy,
        )
        st.failed = list(res.get("failed", []))
        if res["status"] == "timeout":
            raise MissionError("stage-1 planning timed out")
        if res["status"] == "none":
            missing = self._missing_capability(len(live))
            if missing is not None:
                await self._set_status(MissionStatus.FAILED, missing)
                return
            self._to_stage2_undetermined("no informative landmark can be staffed or reached")
            return
        teams = [
            Team(
                landmark=t["landmark"],
                robots=[live[i] for i in t["robots"]],
                slots={live[int(i)]: s for i, s in t["slots"].items()},
            )
            for t in res["teams"]
        ]
        paths = [[(int(c[0]), int(c[1])) for c in p] for p in res["paths"]]
        await self._dispatch(Phase.INFERENCE, live, paths, teams)
        self._speculate(live, paths, teams)
        await self._finish_plan()

    async def _execution_round(self, live: list[str]) -> None:
        st = self.st
        if all(self.robots[r].cell == self.goal(r) for r in live):
            self._drop_speculation("every robot is at its goal")
            await self._complete(live)
            return
        if st.replans > MAX_REPLANS:
            raise MissionError("too many replans")
        res, speculative = await self._stage2_plan(live)
        if res["status"] not in SOLVED:
            raise MissionError(f"stage-2 {res.get('algorithm', 'lcbs')}: {res['status']}")
        paths = [[(int(c[0]), int(c[1])) for c in p] for p in res["paths"]]
        await self._dispatch(
            Phase.EXECUTION,
            live,
            paths,
            [],
            res["costs"],
            speculative=speculative,
            stage2=stage2_summary(res),
        )
        # the other contexts' solves only now: killing a running one respawns its
        # worker, which would compete with the dispatch for the CPU
        self._drop_speculation(f"the belief collapsed to {st.inferred}")
        await self._finish_plan()

    async def _stage2_plan(self, live: list[str]) -> tuple[Result, bool]:
        """LCBS to the goals: the speculative solve when it fits, else a fresh one."""
        ctx = self.st.inferred
        assert ctx is not None
        res = await self._take_speculation(live)
        if res is not None:
            for pt in res.get("trace", []):  # solved ahead: its progress, as it went then
                self._progress(pt, ctx, speculative=True)
            return res, True
        async with progress_channel(lambda pt: self._progress(pt, ctx)) as address:
            res = await self._plan_job(
                mw.navigation_plan,
                self.dspec,
                ctx,
                [self.cell(r) for r in live],
                [self.goal(r) for r in live],
                self.ctx.config.time_limit,
                mw.MAX_EXPANSIONS,
                self.st.stage2,
                address,
            )
        return res, False

    def _progress(self, pt: Point, context: str, speculative: bool = False) -> None:
        """One ``progress`` event: an anytime stage-2 point (best total, lower bound and gap
        per objective, in the objectives' own order; seconds since the solve started)."""
        self.emit(
            "progress",
            {
                **pt,
                "objectives": list(self.dom.costs.names),
                "context": context,
                "stage2": self.st.stage2,
                "speculative": speculative,
                "step": self.st.step,
            },
        )

    def _missing_capability(self, n_live: int) -> str | None:
        """Why stage 1 cannot go on, when it is the team size; ``None`` otherwise."""
        need = [
            (lm.name, lm.team_size)
            for i, lm in enumerate(self.dom.landmarks)
            if self._informative(i)
        ]
        if not need or any(k <= n_live for _, k in need):
            return None
        what = ", ".join(f"{n} needs {k}" for n, k in need)
        lost = ", ".join(self.st.lost) or "none"
        support = ", ".join(sorted(self.b.support))
        return (
            f"not enough robots for any remaining landmark: {what} robots; {n_live} alive"
            f" (lost: {lost}); belief still on {support}"
        )

    def _informative(self, i: int) -> bool:
        """Landmark ``i`` could still change the belief (under noise: expected information
        gain in bits, a landmark read before included; else the paper's reduction)."""
        lm = self.dom.landmarks[i]
        if self.noisy:
            return expected_information_gain(self.b, self.dom.observation_model(i)) > EPS
        return lm.name not in self.st.observed and entropy_reduction(self.b, lm.observations) > EPS

    def _to_stage2_undetermined(self, why: str) -> None:
        self.st.undetermined = True
        self.st.inferred = self.b.most_likely()
        self.emit(
            "undetermined", {"reason": why, "context": self.st.inferred, "step": self.st.step}
        )
        self._start_stage2()

    def _collapse(self) -> None:
        """Stage 1 is done: ``collapsed`` (the paper's ``H = 0``) or, under noise,
        ``decided`` with the posterior, the decision's error probability and the number of
        observations it took."""
        st = self.st
        st.inferred = self.b.most_likely()
        st.collapse_step = st.step
        order = list(self.dom.order_names(st.inferred))
        if self.noisy:
            self.emit(
                "decided",
                {
                    "context": st.inferred,
                    "order": order,
                    "posterior": self.belief_dict(),
                    "error_probability": self.error_probability(),
                    "delta": st.delta,
                    "observations": len(st.observed),
                    "step": st.step,
                },
            )
        else:
            self.emit("collapsed", {"context": st.inferred, "order": order, "step": st.step})
        self._start_stage2()

    def _start_stage2(self) -> None:
        self.st.phase = Phase.EXECUTION
        self.st.stage2_start = {r: len(t) - 1 for r, t in self.st.trajectories.items()}

    async def _complete(self, live: list[str]) -> None:
        st = self.st
        for r in live:
            path = st.trajectories[r][st.stage2_start.get(r, 0) :]
            st.costs[r] = await asyncio.to_thread(mw.path_costs, self.dspec, path, self.goal(r))
        lost = [r for r in st.robots if r not in live]
        detail = f"robots lost: {', '.join(lost)}" if lost else None
        if st.undetermined:
            await self._set_status(MissionStatus.UNDETERMINED, detail or "belief did not collapse")
        else:
            await self._set_status(MissionStatus.COMPLETED, detail)
