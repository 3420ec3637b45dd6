"""Plans in flight: dispatch to the robots, wait for them, then sense (stage 1).

Each robot gets its :class:`schemas.messages.PlanAssignment` (re-sent every second to a
robot that has not acknowledged it through its :class:`schemas.missions.AgentStatus`),
and the mission the :class:`schemas.missions.JointPlan` (the agents keep their slips off
the others' cells with it). The wait ends when every live robot of the plan reports
``done`` or ``deviated``; a robot that makes no progress in time is lost. Sensing asks each
team whose landmark's slots are all held to observe, and fuses the answer when every member
agrees (Eq. 1): persisted first, then published as a :class:`schemas.messages.BeliefUpdate`.

Noisy landmarks (issue 15, :mod:`planner.observation`): every robot of the team reports its
own raw reading; readings are independent given the context, so the team's likelihood is
the product of the robots' (:func:`~planner.observation.team_likelihood`) and the belief is
updated by Bayes' rule (:func:`~planner.observation.bayes_update`). A robot whose reading
disagrees with its team's is evidence, not an inconsistency; a landmark may be sensed
again. Readings with likelihood 0 under every context the belief allows (possible only
with a confusion matrix holding zeros) change nothing: a ``sense_skipped`` event says so.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from typing import Any

from planner.belief import Belief, entropy, update
from planner.errors import InvalidProblem
from planner.observation import bayes_update, shannon_entropy, team_likelihood
from schemas.messages import BeliefUpdate, Observation, PlanAssignment, PlanPhase
from schemas.messages import key as msg_key
from schemas.missions import AgentState, Phase, SenseRequest, member_name, mission_key
from service.missions.speculation import Speculation
from service.missions.state import Cell, CurrentPlan, SenseSlot, Team


def joint_plan_json(mission: str, cur: CurrentPlan, stamp: float) -> str:
    """The :class:`schemas.missions.JointPlan` of the plan in flight ``cur``, as JSON.

    Written directly (the paths come from the planner and are already plain cells):
    validating 35 paths through the model would hold the event loop for ~1-10 ms."""
    return json.dumps(
        {
            "schema_version": 1,
            "mission": mission,
            "stamp": stamp,
            "seq": cur.plan_id,
            "plan_id": cur.plan_id,
            "phase": cur.phase.value,
            "start_step": cur.start_step,
            "paths": {
                r: [[int(c[0]), int(c[1])] for c in p]
                for r, p in zip(cur.ids, cur.paths, strict=True)
            },
        },
        separators=(",", ":"),
    )


class Execution(Speculation):
    async def _dispatch(
        self,
        phase: PlanPhase,
        ids: list[str],
        paths: list[list[Cell]],
        teams: list[Team],
        costs: list[list[int | float]] | None = None,
        speculative: bool = False,
        stage2: dict[str, Any] | None = None,
    ) -> None:
        st = self.st
        st.plan_id += 1
        horizon = max(len(p) for p in paths) - 1
        for r in ids:  # a re-admitted robot was not followed while lost: it is where it is now
            traj = st.trajectories[r]
            if len(traj) < st.step + 1:
                traj.extend([paths[ids.index(r)][0]] * (st.step + 1 - len(traj)))
        sense: dict[str, SenseSlot] = {}
        for t in teams:
            at = st.step + max(len(paths[ids.index(r)]) - 1 for r in t.robots)
            for r in t.robots:
                sense[r] = SenseSlot(landmark=t.landmark, slot=t.slots[r], at=at)
        st.current = CurrentPlan.model_construct(
            plan_id=st.plan_id,
            phase=phase,
            ids=ids,
            paths=[[(int(c[0]), int(c[1])) for c in p] for p in paths],
            teams=teams,
            start_step=st.step,
            horizon=horizon,
            sense=sense,
            recorded=False,
        )
        await self.persist()  # persisted before it is sent; the event may follow
        self._send_plans(ids)
        self.emit(
            "plan",
            {
                "plan_id": st.plan_id,
                "phase": phase.value,
                "start_step": st.step,
                "horizon": horizon,
                "robots": ids,
                "teams": [{"landmark": t.landmark, "robots": t.robots} for t in teams],
                "paths": {r: [list(c) for c in p] for r, p in zip(ids, paths, strict=True)},
                "costs": None if costs is None else dict(zip(ids, costs, strict=True)),
                "speculative": speculative,
                **({} if stage2 is None else {"stage2": stage2}),
            },
        )

    def _send_plans(self, ids: list[str]) -> None:
        """Each robot's assignment, then the joint plan (after them: it is large, and an
        agent only needs it for its slips; until it has it, it does not slip)."""
        cur = self.st.current
        assert cur is not None
        now = time.time()
        out = []
        for r in ids:
            lm = cur.sense.get(r)
            msg = PlanAssignment(
                mission=self.id,
                stamp=now,
                seq=cur.plan_id,
                robot=r,
                plan_id=cur.plan_id,
                phase=cur.phase,
                start_step=cur.start_step,
                path=cur.path(r),
                landmark=lm.landmark if lm else None,
                slot=lm.slot if lm else None,
                sense_at=lm.at if lm else None,
            )
            out.append((msg_key(self.id, r, "plan"), msg.model_dump_json()))
        for k, payload in out:  # built first, then put in one go
            self.ctx.hub.put(k, payload)
        self.ctx.hub.put(mission_key(self.id, "plan"), joint_plan_json(self.id, cur, now))

    async def _finish_plan(self) -> None:
        """Wait for the plan in flight, record where the robots went, then sense."""
        cur = self.st.current
        assert cur is not None
        pid, ids = cur.plan_id, cur.ids
        speeds = [self.robots[r].speed for r in ids] or [1.0]
        budget = self.ctx.config.plan_slack + 3.0 * (cur.horizon + 1) / min(speeds)

        def finished(r: str) -> bool:
            rs = self.robots[r]
            return rs.plan_id == pid and rs.state in (AgentState.DONE, AgentState.DEVIATED)

        def all_done() -> bool:
            return all(r in self.st.lost or finished(r) for r in ids)

        if not cur.recorded:  # (after a restart past this point: already recorded)
            await self._await_plan(cur, budget, finished, all_done)
            cur.recorded = True
        if cur.phase == Phase.INFERENCE:
            await self._sense(cur)
            if not self.settled():
                why = "the belief is not decided" if self.noisy else "the belief did not collapse"
                self._drop_speculation(why)
        self.st.current = None
        if not self._spec_fits():  # else the speculative dispatch, at once, persists it all
            await self.persist()

    async def _await_plan(
        self,
        cur: CurrentPlan,
        budget: float,
        finished: Callable[[str], bool],
        all_done: Callable[[], bool],
    ) -> None:
        st = self.st
        pid, ids = cur.plan_id, cur.ids
        deadline = time.monotonic() + budget
        while not all_done():
            left = deadline - time.monotonic()
            if left <= 0:
                for r in ids:
                    if r not in st.lost and not finished(r):
                        self._lose(r, f"no progress on plan {pid}")
                break
            await self._wait_until(all_done, min(1.0, left))
            late = [
                r
                for r in ids
                if r not in st.lost and self.robots[r].alive and self.robots[r].plan_id < pid
            ]
            if late:
                self._send_plans(late)
        deviated = []
        end_step = cur.start_step
        for r in ids:
            rs = self.robots[r]
            if rs.plan_id == pid:
                st.trajectories[r].extend(rs.trail)
                end_step = max(end_step, rs.step)
                if rs.state == AgentState.DEVIATED:
                    deviated.append(r)
        st.step = max(end_step, cur.start_step + (0 if deviated else cur.horizon))
        for r, t in st.trajectories.items():  # everyone shares the clock: pad the waits
            if r in ids and r not in st.lost:
                t.extend([t[-1]] * (st.step + 1 - len(t)))
        if deviated:
            st.replans += 1
            self.emit(
                "deviation",
                {
                    "plan_id": pid,
                    "robots": deviated,
                    "cells": {r: list(self.robots[r].cell or ()) for r in deviated},
                    "step": st.step,
                },
            )

    async def _sense(self, cur: CurrentPlan) -> None:
        for t in cur.teams:
            # under noise a second reading is new evidence: a landmark may be sensed again
            fresh = self.noisy or t.landmark not in self.st.observed
            if fresh and await self._sense_team(t.landmark):
                break

    async def _sense_team(self, name: str) -> bool:
        """Ask the team on ``name``'s slots to observe; ``True`` when stage 1 is done
        (:meth:`settled`: collapsed, or under noise decided)."""
        st = self.st
        lm = self.dom.landmarks[self.dom.landmark_index(name)]
        on = {
            r: self.robots[r].cell
            for r in st.robots
            if r not in st.lost and self.robots[r].alive and self.robots[r].cell in lm.slots
        }
        if set(on.values()) != set(lm.slots):
            held = len(set(on.values()))
            self._skip(name, f"{held} of {lm.team_size} slots held")
            return False
        team = sorted(on, key=st.robots.index)
        self.answers[name] = {}
        req = SenseRequest(
            mission=self.id,
            stamp=time.time(),
            landmark=name,
            robots=team,
            step=st.step,
            accuracy=st.accuracy,
        )
        self.ctx.hub.put(mission_key(self.id, "sense"), req.model_dump_json())

        def answered() -> bool:
            got = self.answers.get(name, {})
            return all(r in got or r in st.lost for r in team)

        await self._wait_until(answered, self.ctx.config.sense_timeout)
        got = self.answers.pop(name, {})
        if any(r in st.lost for r in team) or set(got) != set(team):
            self._skip(name, "not every member answered")
            return False
        if self.noisy:
            fused = self._fuse(name, team, got)
            if fused is None:
                return False
            nb, obs_name, readings = fused
        else:
            seen = {o.observation for o in got.values()}
            members = {member_name(m): m for m in lm.observations}
            if len(seen) != 1 or next(iter(seen)) not in members:
                self._skip(name, f"inconsistent answers {sorted(seen)}")
                return False
            obs_name = next(iter(seen))
            nb, readings = update(self.b, members[obs_name]), None
        first = min(got.values(), key=lambda o: o.stamp)
        cause = first.model_copy(update={"robots": team, "step": st.step, "observation": obs_name})
        st.belief = list(nb.probs)
        st.observed.append(name)
        await self.persist()  # persisted before anyone is told
        return self._tell(name, team, obs_name, readings, cause)

    def _fuse(
        self, name: str, team: list[str], got: dict[str, Observation]
    ) -> tuple[Belief, str, dict[str, str]] | None:
        """Under noise: the belief after the team's raw readings (Bayes' rule on the product
        of the robots' likelihoods), the team's modal reading (ties: the first member) and
        each robot's reading; ``None`` (and a ``sense_skipped`` event) when a reading names
        no member or the readings are impossible under every context the belief allows."""
        i = self.dom.landmark_index(name)
        model = self.dom.observation_model(i)
        names = [member_name(m) for m in model.members]
        readings = {r: got[r].observation for r in team}
        bad = {r: v for r, v in readings.items() if v not in names}
        if bad:
            what = ", ".join(f"{r} read {v!r}" for r, v in bad.items())
            self._skip(name, f"not a member of its observation set: {what}")
            return None
        idx = [names.index(readings[r]) for r in team]
        modal = max(range(len(names)), key=lambda j: (idx.count(j), -j))
        try:
            nb = bayes_update(self.b, team_likelihood(model, idx), name)
        except InvalidProblem as exc:
            self.emit(
                "sense_skipped",
                {"landmark": name, "reason": str(exc), "readings": readings, "step": self.st.step},
            )
            return None
        return nb, names[modal], readings

    def _tell(
        self,
        name: str,
        team: list[str],
        obs_name: str,
        readings: dict[str, str] | None,
        cause: Observation,
    ) -> bool:
        """Publish the fused belief (:class:`~schemas.messages.BeliefUpdate`) and log the
        observation and belief events; ``True`` when stage 1 is done."""
        st = self.st
        h = entropy(self.b)
        bits = shannon_entropy(self.b)
        err = self.error_probability()
        collapsed = h == 0
        done = self.settled()
        msg = BeliefUpdate(
            mission=self.id,
            stamp=time.time(),
            seq=len(st.observed),
            belief=self.belief_dict(),
            entropy=h,
            step=st.step,
            cause=cause,
            collapsed=collapsed,
            context=self.b.most_likely() if done else None,
            shannon_entropy=bits,
            error_probability=err,
            decided=done,
            readings=readings,
        )
        self.ctx.hub.put(mission_key(self.id, "belief"), msg.model_dump_json())
        obs: dict[str, object] = {
            "landmark": name,
            "robots": team,
            "observation": obs_name,
            "step": st.step,
        }
        if readings is not None:
            obs["readings"] = readings
        self.emit("observation", obs)
        self.emit(
            "belief",
            {
                "belief": self.belief_dict(),
                "entropy": h,
                "shannon_entropy": bits,
                "error_probability": err,
                "step": st.step,
                "cause": name,
                "collapsed": collapsed,
                "decided": done,
            },
        )
        return done

    def _skip(self, name: str, reason: str) -> None:
        self.emit("sense_skipped", {"landmark": name, "reason": reason, "step": self.st.step})
