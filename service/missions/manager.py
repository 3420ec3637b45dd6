"""Every mission of this service process: creation under caps, the hub's admitted robots
and their credentials, routing of hub messages, and loading finished missions on demand.

Only unfinished missions are held in memory (and resumed at start-up); a finished one
leaves memory when its controller ends, and is read back from the store when asked for
(its final ``MissionInfo`` is stored with it, so listing and ``GET`` need not rebuild it).
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import json
import logging
import re
import uuid
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, Protocol

from pydantic import ValidationError

from planner.algorithms import UnknownAlgorithm, parse_stage2
from planner.domain import Domain, parse_domain
from planner.errors import InvalidProblem
from schemas.domain import DomainRef
from schemas.mapping import Limits, inline_domain
from schemas.missions import (
    TERMINAL,
    AgentState,
    MissionInfo,
    MissionRequest,
    MissionStatus,
    ZenohCredential,
)
from service import missions_worker as mw
from service.mission_store import MissionStore
from service.missions.controller import Mission
from service.missions.credentials import Keyring
from service.missions.events import StreamLimits
from service.missions.mission import MissionConfig, MissionError, Pool
from service.missions.state import MissionRecord

log = logging.getLogger("service.missions")

LOADED_CACHE = 4  #: finished missions kept in memory after being read back


class HubControl(Protocol):
    def put(self, key: str, payload: str) -> None: ...

    async def admit(self, robots: dict[tuple[str, str], ZenohCredential | None]) -> None: ...


@dataclass
class Caps:
    """Caps on unfinished missions: in total and per owner."""

    missions: int = 64
    per_owner: int = 16


def inline_label(dom: Domain, digest: str) -> str:
    """The ``domain`` a mission on an inline domain reports, e.g. ``inline:tiny:3f2a91c0``."""
    safe = re.sub(r"[^A-Za-z0-9_.\-]", "-", dom.name)[:40] or "domain"
    return f"inline:{safe}:{digest[:8]}"


def digest_of(doc: dict[str, Any]) -> tuple[str, str]:
    """``(digest, canonical JSON)`` of an inline domain document."""
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest(), text


class MissionManager:
    def __init__(
        self,
        pool: Pool,
        domains: dict[str, Domain],
        hub: HubControl,
        store: MissionStore,
        config: MissionConfig,
        keyring: Keyring | None = None,
        caps: Caps | None = None,
        streams: StreamLimits | None = None,
    ) -> None:
        self.pool = pool
        self.domains = domains
        self.hub = hub
        self.store = store
        self.config = config
        self.keyring = keyring  #: ``None``: the hub does not authenticate robots
        self.caps = caps or Caps()
        self.streams = streams or StreamLimits()
        self.missions: dict[str, Mission] = {}  #: the unfinished ones (and finishing)
        self._loaded: OrderedDict[str, Mission] = OrderedDict()
        self._revoke: asyncio.TimerHandle | None = None
        self._bg: set[asyncio.Task[None]] = set()

    # -- start-up ---------------------------------------------------------------------------
    async def load(self) -> None:
        """Check every stored row; quarantine the unreadable ones; build the unfinished
        missions (not started: :meth:`launch_all`)."""
        await self.store.open()
        for row in await self.store.rows():
            try:
                rec = MissionRecord.model_validate_json(row.state)
                if row.info is not None:
                    MissionInfo.model_validate_json(row.info)
                if rec.status in TERMINAL:
                    continue
                m = await self._build(rec, await self.store.events(row.id))
            except (ValidationError, ValueError, MissionError) as exc:
                reason = _short(exc)
                log.error("mission row quarantined", extra={"mission": row.id, "why": reason})
                await self.store.quarantine(row.id, reason)
                continue
            self.missions[m.id] = m

    def launch_all(self) -> None:
        for m in self.missions.values():
            log.info("resuming mission", extra={"mission": m.id, "phase": m.st.phase})
            self._launch(m)

    @property
    def problems(self) -> list[str]:
        return list(self.store.problems)

    async def _domain_of(self, rec: MissionRecord) -> tuple[Domain, mw.DomainSpec]:
        if rec.digest is None:
            dom = self.domains.get(rec.domain)
            if dom is None:
                raise MissionError(f"unknown built-in domain {rec.domain!r}")
            return dom, rec.domain
        text = await self.store.domain(rec.digest)
        if text is None:
            raise MissionError(f"inline domain {rec.digest[:8]} is missing from the store")
        dom = await asyncio.to_thread(parse_domain, json.loads(text), allow_files=False)
        return dom, (rec.digest, text)

    async def _build(self, rec: MissionRecord, events: list[dict[str, Any]]) -> Mission:
        dom, spec = await self._domain_of(rec)
        return Mission(rec, dom, spec, self, events)

    def _launch(self, m: Mission) -> None:
        m.task = asyncio.get_running_loop().create_task(m.run(), name=f"mission-{m.id}")
        mid = m.id

        def ended(_: asyncio.Task[None]) -> None:
            self._ended(mid)

        m.task.add_done_callback(ended)

    def _ended(self, mid: str) -> None:
        """A controller ended: a finished mission leaves memory; its robots are revoked."""
        m = self.missions.get(mid)
        if m is None or not m.finished:
            return  # stopped by close(): it resumes at the next start
        del self.missions[mid]
        if self._revoke is None:  # soon after: the agents hear the final status first
            self._revoke = asyncio.get_running_loop().call_later(3.0, self._readmit)

    def _readmit(self) -> None:
        self._revoke = None
        task = asyncio.get_running_loop().create_task(self.admit(), name="hub-admit")
        self._bg.add(task)
        task.add_done_callback(self._bg.discard)

    def admitted(self) -> dict[tuple[str, str], ZenohCredential | None]:
        return {
            (m.id, r): self.credential(m.id, r) for m in self.missions.values() for r in m.st.robots
        }

    def credential(self, mission: str, robot: str) -> ZenohCredential | None:
        return None if self.keyring is None else self.keyring.credential(mission, robot)

    async def admit(self) -> None:
        """Tell the hub which robots may connect: those of the unfinished missions."""
        await self.hub.admit(self.admitted())

    # -- queries ----------------------------------------------------------------------------
    def live_count(self, owner: str | None = None) -> int:
        """Missions not finished yet, of ``owner`` (every owner's when ``None``)."""
        return sum(
            1
            for m in self.missions.values()
            if not m.finished and (owner is None or m.owner == owner)
        )

    async def get(self, mid: str) -> Mission | None:
        """A mission, unfinished from memory, finished read back from the store."""
        m = self.missions.get(mid) or self._loaded.get(mid)
        if m is not None:
            return m
        row = await self.store.row(mid)
        if row is None:
            return None
        try:
            rec = MissionRecord.model_validate_json(row.state)
            m = await self._build(rec, await self.store.events(mid))
            if row.info is not None:
                _restore_robots(m, MissionInfo.model_validate_json(row.info))
        except (ValidationError, ValueError, MissionError) as exc:
            await self.store.quarantine(mid, _short(exc))
            return None
        self._loaded[mid] = m
        while len(self._loaded) > LOADED_CACHE:
            self._loaded.popitem(last=False)
        return m

    async def info(self, mid: str) -> MissionInfo | None:
        m = self.missions.get(mid)
        if m is not None:
            return m.info()
        row = await self.store.row(mid)
        if row is None or row.info is None:
            return None
        try:
            return MissionInfo.model_validate_json(row.info)
        except ValidationError as exc:
            await self.store.quarantine(mid, _short(exc))
            return None

    async def page(self, offset: int, limit: int) -> tuple[int, list[MissionInfo]]:
        """Missions newest first: ``(total, this page)``."""
        total, rows = await self.store.page(offset, limit)
        out = []
        for mid, text in rows:
            m = self.missions.get(mid)
            if m is not None:
                out.append(m.info())
            elif text is not None:
                with contextlib.suppress(ValidationError):
                    out.append(MissionInfo.model_validate_json(text))
        return total, out

    # -- hub input --------------------------------------------------------------------------
    def on_message(self, kind: str, mission: str, robot: str, msg: Any, at: float) -> None:
        m = self.missions.get(mission)
        if m is not None:
            m.on_message(kind, robot, msg, at)

    # -- creation and cancelling ------------------------------------------------------------
    def _resolve(
        self, req: MissionRequest, limits: Limits
    ) -> tuple[Domain, str, tuple[str, str] | None, int | None]:
        """The request's domain: (domain, reported name, (digest, JSON) if inline, count)."""
        ref = req.domain
        if isinstance(ref, str):
            ref = DomainRef(name=ref)
        if ref.inline is None:
            dom = self.domains.get(ref.name or "")
            if dom is None:
                field = "body.domain" if isinstance(req.domain, str) else "body.domain.name"
                raise MissionError(
                    f"unknown built-in domain {ref.name!r}; have {', '.join(self.domains)}", field
                )
            return dom, str(ref.name), None, ref.robots
        parsed, issues = inline_domain(ref.inline, limits, "body.domain.inline")
        if parsed is None:
            raise MissionError(issues[0].reason, issues[0].field)
        digest, text = digest_of(ref.inline)
        return parsed, inline_label(parsed, digest), (digest, text), ref.robots

    def _check_caps(self, owner: str | None) -> None:
        if self.live_count() >= self.caps.missions:
            raise MissionError(f"{self.caps.missions} missions are running (the cap)", "body")
        if owner is not None and self.live_count(owner) >= self.caps.per_owner:
            raise MissionError(
                f"{owner} has {self.caps.per_owner} missions running (the cap per owner)", "body"
            )

    async def create(
        self, req: MissionRequest, limits: Limits | None = None, owner: str | None = None
    ) -> Mission:
        """Start ``req`` (``limits``: the server's size limits on an inline domain; ``owner``:
        who asks, kept with the mission for per-owner quotas). Raises
        :class:`MissionError` naming the field at fault, or :class:`TooManyMissions`."""
        if self.live_count() >= self.caps.missions or (
            owner is not None and self.live_count(owner) >= self.caps.per_owner
        ):
            try:
                self._check_caps(owner)
            except MissionError as exc:
                raise TooManyMissions(str(exc)) from None
        dom, label, inline, count = await asyncio.to_thread(self._resolve, req, limits or Limits())
        robots: int | list[str] = req.robots
        if count is not None:
            n = robots if isinstance(robots, int) else len(robots)
            if "robots" not in req.model_fields_set:
                robots = count
            elif n != count:
                raise MissionError(
                    f"domain.robots is {count} but robots gives {n}", "body.domain.robots"
                )
        ids = [f"r{i}" for i in range(robots)] if isinstance(robots, int) else robots
        if len(set(ids)) != len(ids):
            raise MissionError("robot ids must be unique", "body.robots")
        if len(ids) > dom.max_robots:
            raise MissionError(
                f"{len(ids)} robots; {label} defines {dom.max_robots}", "body.robots"
            )
        if self.keyring is not None and self.keyring.room() < len(ids):
            raise TooManyMissions(  # each robot takes a hub login slot never issued before
                f"the hub has {self.keyring.room()} zenoh login slots left for"
                f" {len(ids)} robots; a new set starts when no mission is unfinished"
            )
        if req.true_context is not None and req.true_context not in dom.context_names:
            raise MissionError(
                f"unknown context {req.true_context!r}; have {list(dom.context_names)}",
                "body.true_context",
            )
        if req.accuracy is not None:
            try:
                dom.with_accuracy(req.accuracy)
            except InvalidProblem as exc:
                raise MissionError(str(exc), "body.accuracy") from None
        stage2 = _stage2(req.stage2)
        mid = req.id or uuid.uuid4().hex[:12]
        if mid in self.missions or await self.store.row(mid) is not None:
            raise MissionError(f"mission {mid!r} exists", "body.id")
        rec = MissionRecord(
            id=mid,
            domain=label,
            digest=None if inline is None else inline[0],
            algorithm=req.stage1.value,
            stage2=stage2,
            true_context=req.true_context,
            owner=owner,
            robots=ids,
            belief=list(dom.prior.probs),
            accuracy=req.accuracy,
            delta=req.delta,
            trajectories={r: [dom.starts[i]] for i, r in enumerate(ids)},
        )
        if inline is not None:
            await self.store.save_domain(*inline)
        m = Mission(rec, dom, label if inline is None else inline, self)
        self.missions[mid] = m
        await m.persist()
        await self.admit()  # its robots may connect from now on
        self._launch(m)
        return m

    async def cancel(self, mid: str) -> MissionInfo | None:
        m = self.missions.get(mid)
        if m is None:
            return await self.info(mid)
        if not m.finished:
            if m.task is not None:
                m.task.cancel()
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await m.task
            await m._set_status(MissionStatus.CANCELLED, "cancelled by DELETE")
            self._ended(mid)
        return m.info()

    async def close(self) -> None:
        """Stop every controller (the missions stay ``running`` in the store) and the store."""
        if self._revoke is not None:
            self._revoke.cancel()
        ms = list(self.missions.values())
        tasks = [m.task for m in ms if m.task is not None]
        for t in tasks:
            t.cancel()
        for t in tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await t
        for m in ms + list(self._loaded.values()):
            m.log.close_all()
        await self.store.close()


class TooManyMissions(MissionError):
    """A cap on unfinished missions is reached (answered 429)."""


def _restore_robots(m: Mission, info: MissionInfo) -> None:
    """A finished mission read back: its robots as they were at the end."""
    for ri in info.robots:
        rs = m.robots.get(ri.id)
        if rs is not None:
            rs.alive, rs.cell, rs.plan_id = ri.alive, ri.cell, ri.plan_id
            rs.state = None if ri.state is None else AgentState(ri.state)


def _stage2(name: str) -> str:
    """The request's stage-2 planner, checked against the registry (one that takes the
    inferred context's order); a :class:`MissionError` on ``body.stage2`` otherwise."""
    try:
        choice = parse_stage2(name)
    except UnknownAlgorithm as exc:
        raise MissionError(str(exc), "body.stage2") from None
    if not choice.info.takes_order:
        raise MissionError(
            f"{choice} takes no order: a mission plans under the inferred context's order",
            "body.stage2",
        )
    return str(choice)


def _short(exc: Exception) -> str:
    return " ".join(str(exc).split())[:300]
