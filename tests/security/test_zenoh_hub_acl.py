"""The service's hub on loopback (:class:`service.zenoh_hub.Hub`, the real zenoh router
session) against rogue and misbehaving clients. Access control drops silently: every test
checks what arrives, never what was sent."""

from __future__ import annotations

import asyncio
import json
import secrets
import threading
import time
from collections.abc import Awaitable, Callable
from typing import Any

import pytest
import zenoh

from robot_agent.launch import free_port
from robot_agent.session import client_config
from schemas.messages import Pose
from schemas.missions import AgentState, AgentStatus, ZenohCredential
from service.missions.credentials import Keyring, SlotsExhausted
from service.zenoh_hub import Hub

pytestmark = pytest.mark.timeout(60)

M = "m1"
SLOTS = 16  #: a small pool: the hub's access-control rules grow with it


def keys() -> Keyring:
    return Keyring(secrets.token_bytes(32), slots=SLOTS)


def cred(robot: str, mission: str = M, ring: Keyring | None = None) -> ZenohCredential:
    """A login of ``ring`` (by default a pool of its own: a login no hub here knows)."""
    return (ring or keys()).credential(mission, robot)


def pose(robot: str, mission: str = M) -> str:
    return Pose(
        mission=mission, stamp=time.time(), robot=robot, x=1, y=0, heading=0, cell=(1, 0), step=0
    ).model_dump_json()


class Got:
    def __init__(self) -> None:
        self.msgs: list[tuple[str, str, str, Any]] = []

    def __call__(self, kind: str, mission: str, robot: str, msg: Any, at: float) -> None:
        self.msgs.append((kind, mission, robot, msg))

    def of(self, kind: str) -> list[tuple[str, str, Any]]:
        return [(m, r, x) for k, m, r, x in self.msgs if k == kind]


async def eventually(pred: Callable[[], bool], timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        await asyncio.sleep(0.05)
    return pred()


class Clients:
    def __init__(self, endpoint: str) -> None:
        self.endpoint = endpoint
        self.sessions: list[zenoh.Session] = []

    def open(self, c: ZenohCredential | None) -> zenoh.Session:
        s = zenoh.open(client_config(self.endpoint, credential=c))
        self.sessions.append(s)
        return s

    def close(self) -> None:
        for s in self.sessions:
            s.close()


def with_hub(body: Callable[[Any], Awaitable[None]]) -> None:
    """Run ``body((hub, received, clients))`` with a hub admitting r0 and r1 of m1 (their
    logins: ``cred(robot, ring=hub.keyring)``)."""

    async def go() -> None:
        ring = keys()
        h = Hub(f"tcp/127.0.0.1:{free_port()}", keyring=ring)
        got = Got()
        await h.open(got, {(M, "r0"): cred("r0", ring=ring), (M, "r1"): cred("r1", ring=ring)})
        clients = Clients(h.listen)
        try:
            await body((h, got, clients))
        finally:
            clients.close()
            await h.close()

    asyncio.run(go())


async def _a_client_with_no_or_wrong_credentials_is_refused_at_connect(hub: Any) -> None:
    h, got, clients = hub
    with pytest.raises(zenoh.ZError):
        clients.open(None)
    wrong = cred("r0", ring=h.keyring).model_copy(update={"password": "x" * 40})
    with pytest.raises(zenoh.ZError):
        clients.open(wrong)
    with pytest.raises(zenoh.ZError):  # a login of another service (another secret)
        clients.open(cred("r0"))


def raw_client(endpoint: str, c: ZenohCredential) -> zenoh.Config:
    """``c``'s login without its namespace: a rogue agent writing keys as it likes."""
    conf = client_config(endpoint)
    conf.insert_json5("transport/auth/usrpwd", json.dumps({"user": c.user, "password": c.password}))
    return conf


async def _r1_cannot_publish_as_r0_nor_as_the_service(hub: Any) -> None:
    h, got, clients = hub
    c0, c1 = cred("r0", ring=h.keyring), cred("r1", ring=h.keyring)
    s1 = await asyncio.to_thread(clients.open, c1)
    s1.declare_publisher(f"mrcussp/v1/{M}/robots/r1/pose")  # as the agent does
    rogue = await asyncio.to_thread(zenoh.open, raw_client(h.listen, c1))
    clients.sessions.append(rogue)
    s0 = await asyncio.to_thread(clients.open, c0)
    heard: list[tuple[str, str]] = []
    # r0 subscribes to exactly what its agent reads
    subs = [
        s0.declare_subscriber(
            k, lambda smp: heard.append((str(smp.key_expr), smp.payload.to_string()))
        )
        for k in (
            f"mrcussp/v1/{M}/robots/r0/plan",
            f"mrcussp/v1/{M}/plan",
            f"mrcussp/v1/{M}/sense",
            f"mrcussp/v1/{M}/belief",
            f"mrcussp/v1/{M}/status",
        )
    ]
    await asyncio.sleep(0.3)
    for _ in range(5):
        s1.put(f"mrcussp/v1/{M}/robots/r0/pose", pose("r0"))  # as r0: dropped
        s1.put(f"mrcussp/v1/{M}/robots/r1/pose", pose("r0"))  # lying payload: rejected
        s1.put(f"mrcussp/v1/{M}/robots/r1/pose", pose("r1"))  # its own: delivered
        s1.put(f"mrcussp/v1/{M}/robots/r0/plan", "forged plan")
        s1.put(f"mrcussp/v1/{M}/status", "forged cancelled")
        s1.put(f"mrcussp/v1/{M}/plan", "forged joint plan")
        s1.put(f"mrcussp/v1/{M}/belief", "forged belief")
        s1.put(f"mrcussp/v1/{M}/sense", "forged sense request")
        # without its namespace, or in r0's: refused by access control
        rogue.put(f"mrcussp/v1/{M}/robots/r0/pose", pose("r0"))
        rogue.put(f"mrcussp/v1/{M}/robots/r1/pose", pose("r1"))
        rogue.put(f"{c0.namespace}/mrcussp/v1/{M}/robots/r0/pose", pose("r0"))
        rogue.put(f"{c0.namespace}/mrcussp/v1/{M}/status", "forged cancelled")
        rogue.put(f"{c0.namespace}/mrcussp/v1/{M}/robots/r0/plan", "forged plan")
        await asyncio.sleep(0.05)
    h.put(f"mrcussp/v1/{M}/status", "the service's status")  # the control: it does arrive
    assert await eventually(lambda: len(got.of("pose")) >= 5 and len(heard) >= 1)
    await asyncio.sleep(0.5)
    assert {(m, r) for m, r, _ in got.of("pose")} == {(M, "r1")}
    assert len(got.of("pose")) == 5 and h.rejected >= 5
    assert heard == [(f"mrcussp/v1/{M}/status", "the service's status")]
    for sub in subs:
        sub.undeclare()


async def _a_robot_hears_its_plan_and_the_mission_topics_but_not_anothers_plan(hub: Any) -> None:
    h, _, clients = hub
    s0 = await asyncio.to_thread(clients.open, cred("r0", ring=h.keyring))
    c1 = cred("r1", ring=h.keyring)
    s1 = await asyncio.to_thread(clients.open, c1)
    rogue = await asyncio.to_thread(zenoh.open, raw_client(h.listen, c1))
    clients.sessions.append(rogue)
    h0: list[str] = []
    h1: list[str] = []
    subs = [
        s0.declare_subscriber(
            f"mrcussp/v1/{M}/robots/r0/plan", lambda s: h0.append(str(s.key_expr))
        ),
        s0.declare_subscriber(f"mrcussp/v1/{M}/status", lambda s: h0.append(str(s.key_expr))),
        s1.declare_subscriber(
            f"mrcussp/v1/{M}/robots/r0/plan", lambda s: h1.append(str(s.key_expr))
        ),
        s1.declare_subscriber(f"mrcussp/v1/{M}/**", lambda s: h1.append(str(s.key_expr))),
        rogue.declare_subscriber("**", lambda s: h1.append(str(s.key_expr))),
    ]
    await asyncio.sleep(0.3)
    h.put(f"mrcussp/v1/{M}/robots/r0/plan", "{}")
    h.put(f"mrcussp/v1/{M}/status", "{}")
    assert await eventually(lambda: len(h0) == 2)
    await asyncio.sleep(0.3)
    assert sorted(h0) == [f"mrcussp/v1/{M}/robots/r0/plan", f"mrcussp/v1/{M}/status"]
    assert h1 == [f"mrcussp/v1/{M}/status"]  # r1's copy of the status; none of r0's plan
    for s in subs:
        s.undeclare()


async def _statuses_of_robots_in_no_mission_are_dropped_before_parsing(hub: Any) -> None:
    h, got, clients = hub
    s0 = await asyncio.to_thread(clients.open, cred("r0", ring=h.keyring))
    st = AgentStatus(
        mission="ghost",
        stamp=time.time(),
        robot="r9",
        state=AgentState.IDLE,
        cell=(0, 0),
        step=0,
        speed=1,
    ).model_dump_json()
    for _ in range(200):
        s0.put("mrcussp/v1/ghost/robots/r9/status", st)  # reaches no subscriber
    await asyncio.sleep(0.5)
    assert got.of("status") == []


class Chatter:
    """A robot's poses, put every 10 ms from a thread of its own, each with its number in
    ``step``; and what it hears of the mission's status."""

    def __init__(self, session: zenoh.Session, mission: str, robot: str) -> None:
        self.session, self.mission, self.robot = session, mission, robot
        self.sent = 0
        self.heard: list[str] = []
        self.stop = threading.Event()
        self.sub = session.declare_subscriber(
            f"mrcussp/v1/{mission}/status", lambda s: self.heard.append(s.payload.to_string())
        )
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        pub = self.session.declare_publisher(f"mrcussp/v1/{self.mission}/robots/{self.robot}/pose")
        while not self.stop.is_set():
            p = Pose(
                mission=self.mission,
                stamp=time.time(),
                robot=self.robot,
                x=1,
                y=0,
                heading=0,
                cell=(1, 0),
                step=self.sent,
            )
            pub.put(p.model_dump_json())
            self.sent += 1
            time.sleep(0.01)
        pub.undeclare()


async def _a_second_missions_start_and_end_lose_nothing_of_the_first(hub: Any) -> None:
    h, got, clients = hub
    ring = h.keyring
    s0 = await asyncio.to_thread(clients.open, cred("r0", ring=ring))
    tok = s0.liveliness().declare_token(f"mrcussp/v1/{M}/robots/r0/alive")
    assert await eventually(lambda: (M, "r0", True) in got.of("alive"))
    robot = Chatter(s0, M, "r0")
    await asyncio.sleep(0.3)  # its subscriber reached the hub
    robot.thread.start()
    said = 0

    async def talk(seconds: float) -> None:  # the service's status, every 10 ms
        nonlocal said
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            h.put(f"mrcussp/v1/{M}/status", str(said))
            said += 1
            await asyncio.sleep(0.01)

    await talk(0.3)
    both = {(M, "r0"): cred("r0", ring=ring), (M, "r1"): cred("r1", ring=ring)}
    c2 = cred("r0", "m2", ring=ring)
    await h.admit({**both, ("m2", "r0"): c2})  # a second mission starts
    s2 = await asyncio.to_thread(clients.open, c2)
    await asyncio.sleep(0.3)
    s2.put("mrcussp/v1/m2/robots/r0/pose", pose("r0", "m2"))
    await talk(0.3)
    assert ("m2", "r0") in {(m, r) for m, r, _ in got.of("pose")}
    await h.admit(both)  # and ends
    await talk(0.5)
    robot.stop.set()
    robot.thread.join()
    mine = lambda: sorted(x.step for m, r, x in got.of("pose") if (m, r) == (M, "r0"))  # noqa: E731
    assert await eventually(lambda: len(mine()) >= robot.sent and len(robot.heard) >= said)
    await asyncio.sleep(0.2)
    assert mine() == list(range(robot.sent)), f"{robot.sent - len(set(mine()))} poses lost"
    assert robot.heard == [str(k) for k in range(said)]
    assert (M, "r0", False) not in got.of("alive") and h.reopens == 0
    # the robot of the ended mission: nothing it says arrives, nothing of its mission reaches it
    n = len(got.of("pose"))
    heard2: list[str] = []
    sub2 = s2.declare_subscriber(  # (not its own puts: a session hears those itself)
        "mrcussp/v1/m2/status", lambda s: heard2.append(str(s.key_expr))
    )
    await asyncio.sleep(0.2)
    for _ in range(20):
        s2.put("mrcussp/v1/m2/robots/r0/pose", pose("r0", "m2"))
        s2.put(f"mrcussp/v1/{M}/robots/r0/pose", pose("r0"))
        h.put("mrcussp/v1/m2/status", "{}")
    await asyncio.sleep(0.5)
    assert len(got.of("pose")) == n and heard2 == []
    sub2.undeclare()
    robot.sub.undeclare()
    tok.undeclare()
    # when no mission is unfinished, the pool starts anew: the old logins are refused
    await h.admit({})
    assert h.reopens == 1
    for c in (c2, both[(M, "r0")]):
        with pytest.raises(zenoh.ZError):
            await asyncio.to_thread(clients.open, c)
    c3 = cred("r0", "m3", ring=ring)
    await h.admit({("m3", "r0"): c3})
    s3 = await asyncio.to_thread(clients.open, c3)
    await asyncio.sleep(0.3)
    s3.put("mrcussp/v1/m3/robots/r0/pose", pose("r0", "m3"))
    assert await eventually(lambda: ("m3", "r0") in {(m, r) for m, r, _ in got.of("pose")})


def test_a_client_with_no_or_wrong_credentials_is_refused_at_connect() -> None:
    with_hub(_a_client_with_no_or_wrong_credentials_is_refused_at_connect)


def test_r1_cannot_publish_as_r0_nor_as_the_service() -> None:
    with_hub(_r1_cannot_publish_as_r0_nor_as_the_service)


def test_a_robot_hears_its_plan_and_the_mission_topics_but_not_anothers_plan() -> None:
    with_hub(_a_robot_hears_its_plan_and_the_mission_topics_but_not_anothers_plan)


def test_statuses_of_robots_in_no_mission_are_dropped_before_parsing() -> None:
    with_hub(_statuses_of_robots_in_no_mission_are_dropped_before_parsing)


def test_a_second_missions_start_and_end_lose_nothing_of_the_first() -> None:
    with_hub(_a_second_missions_start_and_end_lose_nothing_of_the_first)


def test_a_released_slot_is_never_issued_again_in_its_generation(tmp_path: Any) -> None:
    ring = Keyring.from_file(tmp_path / "secret", slots=3)
    a = ring.credential("m1", "r0")
    assert ring.credential("m1", "r0") == a  # one robot, one slot
    ring.retain(set())
    b = ring.credential("m2", "r0")
    assert b.user != a.user and ring.room() == 1
    again = Keyring.from_file(tmp_path / "secret", slots=3)  # a restarted service
    assert again.credential("m2", "r0") == b and again.room() == 1
    again.credential("m2", "r1")
    with pytest.raises(SlotsExhausted):
        again.credential("m2", "r2")
    assert not again.rotate()  # robots hold slots
    again.retain(set())
    assert again.rotate() and again.room() == 3
    assert again.credential("m3", "r0").user not in {a.user, b.user}


def test_an_unreadable_slots_file_is_set_aside_not_fatal(tmp_path: Any) -> None:
    ring = Keyring.from_file(tmp_path / "secret", slots=3)
    ring.credential("m1", "r0")
    (tmp_path / "secret-slots.json").write_text('{"generation": "g", "next": 9, "held": []}')
    again = Keyring.from_file(tmp_path / "secret", slots=3)
    assert again.problem is not None and "does not fit" in again.problem
    assert (tmp_path / "secret-slots.json.bad").exists() and again.room() == 3
