"""Live missions end to end: the real service (``mrcussp serve``) and one real
``mrcussp agent`` process per robot, over zenoh on 127.0.0.1 with free ports.

Every test is bounded (pytest-timeout and bounded waits) and stops every process it started
in ``finally`` (:meth:`robot_agent.launch.Fleet.close`, by pid)."""

from __future__ import annotations

import signal

import pytest

from robot_agent.launch import Fleet

pytestmark = pytest.mark.timeout(150)

IDS = [f"r{i}" for i in range(5)]


def _start(fleet: Fleet, mission: str, domain: str, ctx: str, speed: float = 8.0) -> None:
    fleet.start_service()
    for r in IDS:
        fleet.start_agent(r, mission, domain, ctx, speed=speed)
    fleet.request(
        "POST", "/missions", {"id": mission, "domain": domain, "robots": IDS, "true_context": ctx}
    )


def _done(info: dict) -> bool:
    return info.get("status") in ("completed", "undetermined", "failed", "cancelled")


def _at_goals(info: dict) -> list[str]:
    return [r["id"] for r in info["robots"] if r["alive"] and r["cell"] == r["goal"]]


@pytest.mark.parametrize(
    ("domain", "ctx"),
    [
        ("salp-hardware", "coral-sensitive"),
        ("warehouse", "congested"),
        ("forestfire", "dense-smoke"),
    ],
)
def test_five_robot_mission_infers_the_context_and_reaches_every_goal(tmp_path, domain, ctx):
    fleet = Fleet(tmp_path)
    try:
        _start(fleet, "m1", domain, ctx)
        events = list(fleet.events("m1", timeout=120))
        info = fleet.request("GET", "/missions/m1")
        assert info["status"] == "completed", info["detail"]
        assert info["collapsed"] and info["inferred_context"] == ctx
        assert sorted(_at_goals(info)) == IDS
        kinds = [k for k, _ in events]
        assert "belief" in kinds and "collapsed" in kinds and kinds[-1] == "status"
        phases = [d["phase"] for k, d in events if k == "plan"]
        assert phases[0] == "inference" and phases[-1] == "execution"
        assert set(info["costs"]) == set(IDS)
        # the agents exit by themselves on the mission's final status
        assert all(code == 0 for code in fleet.wait_agents(15).values())
    finally:
        fleet.close()


def test_killed_agent_ends_collapsed_at_goals_or_failed_naming_the_landmark(tmp_path):
    fleet = Fleet(tmp_path)
    try:
        _start(fleet, "m2", "salp-hardware", "nominal", speed=5.0)
        fleet.wait_status("m2", lambda i: i.get("plan_id", 0) >= 1, timeout=60)
        victim = fleet.agents["r2"]
        victim.send_signal(signal.SIGKILL)  # its own pid, mid-plan
        victim.wait(10)
        info = fleet.wait_status("m2", _done, timeout=90)
        assert "r2" in info["lost"]
        survivors = [r for r in IDS if r != "r2"]
        if info["status"] == "failed":
            # 4 robots cannot staff the 5-slot cave, the only landmark that separates
            # coral-sensitive from nominal
            assert "not enough robots" in info["detail"] and "cave needs 5" in info["detail"]
            assert info["entropy"] >= 1
        else:
            assert info["status"] == "completed" and info["collapsed"]
            assert sorted(_at_goals(info)) == survivors
        events = fleet.request("GET", "/missions/m2/replay")["events"]
        assert any(e["type"] == "robot_lost" and e["data"]["robot"] == "r2" for e in events)
    finally:
        fleet.close()


def test_service_restart_mid_mission_resumes_it(tmp_path):
    fleet = Fleet(tmp_path)
    try:
        _start(fleet, "m3", "salp-hardware", "coral-sensitive", speed=4.0)
        before = fleet.wait_status("m3", lambda i: i.get("plan_id", 0) >= 1, timeout=60)
        assert before["status"] == "running"
        assert fleet.stop_service(signal.SIGTERM) is not None  # mid-plan: robots still driving
        fleet.start_service()
        info = fleet.wait_status("m3", _done, timeout=90)
        assert info["status"] == "completed", info["detail"]
        assert info["inferred_context"] == "coral-sensitive"
        assert sorted(_at_goals(info)) == IDS
        replay = fleet.request("GET", "/missions/m3/replay")
        statuses = [e["data"] for e in replay["events"] if e["type"] == "status"]
        assert [s["status"] for s in statuses].count("running") == 1  # one start...
        assert statuses[-1]["status"] == "completed"
        # ...and the history of the first service process survived the restart
        assert replay["events"][0]["seq"] == 1
        assert any(e["type"] == "resumed" for e in replay["events"])
        assert any(e["type"] == "plan" and e["data"]["plan_id"] == 1 for e in replay["events"])
    finally:
        fleet.close()
