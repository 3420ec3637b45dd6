"""``/domains``, ``/domains/{name}`` and ``/plan`` on a built-in domain, in process."""

from __future__ import annotations

import pytest
from helpers_service import InProcess, assert_schema

BUILTINS = {"salp", "warehouse", "forestfire", "salp-hardware", "warehouse-hardware"}


def test_list_domains(api: InProcess) -> None:
    r = api.get("/domains")
    assert r.status_code == 200
    by_name = {d["name"]: d for d in r.json()}
    assert set(by_name) >= BUILTINS
    for d in r.json():
        assert_schema("DomainSummary", d)
    salp = by_name["salp"]
    assert salp["objectives"] == ["energy", "coral", "time"]
    assert {c["name"] for c in salp["contexts"]} == {"strong-current", "coral-sensitive", "nominal"}


def test_get_domain(api: InProcess) -> None:
    r = api.get("/domains/salp-hardware")
    assert r.status_code == 200
    body = r.json()
    assert_schema("DomainDetail", body)
    assert len(body["grid"]) == body["height"] and len(body["grid"][0]) == body["width"]
    assert all(o.get("layer") is None for o in body["objectives"])
    assert abs(sum(body["prior"].values()) - 1) < 1e-9
    for lm in body["landmarks"]:
        assert len(lm["slots"]) == lm["team_size"]
    full = api.get("/domains/salp-hardware?layers=true").json()
    assert all(len(o["layer"]) == body["height"] for o in full["objectives"])
    r = api.get("/domains/atlantis")
    assert r.status_code == 404 and r.json()["error"] == "not_found"
    assert "salp" in r.json()["message"]
    assert_schema("ErrorResponse", r.json())


@pytest.mark.parametrize("context", ["strong-current", "nominal"])
def test_plan_on_builtin_domain(api: InProcess, context: str) -> None:
    detail = api.get("/domains/salp-hardware").json()
    r = api.post(
        "/plan", json={"domain": {"name": "salp-hardware", "robots": 3}, "context": context}
    )
    assert r.status_code == 200, r.json()
    body = r.json()
    assert_schema("PlanResponse", body)
    assert body["status"] == "optimal"
    order = next(c["order"] for c in detail["contexts"] if c["name"] == context)
    assert body["order_names"] == order and body["context"] == context
    assert [p[0] for p in body["paths"]] == detail["starts"][:3]
    assert [p[-1] for p in body["paths"]] == detail["goals"][:3]
    # the independent validator agrees, on the same problem given inline
    inline = api.get("/domains/salp-hardware?layers=true").json()
    problem = {
        "grid": inline["grid"],
        "objectives": inline["objectives"],
        "starts": inline["starts"][:3],
        "goals": inline["goals"][:3],
    }
    v = api.post(
        "/validate", json={"problem": problem, "paths": body["paths"], "costs": body["costs"]}
    )
    assert v.json()["valid"] is True, v.json()


@pytest.mark.parametrize(
    "request_body,field,words",
    [
        ({"domain": {"name": "atlantis"}}, "body.domain.name", "unknown built-in domain"),
        ({"domain": {"name": "salp-hardware", "robots": 99}}, "body.domain.robots", "defines"),
        (
            {"domain": {"name": "salp-hardware", "robots": 2}, "context": "storm"},
            "body.context",
            "unknown context 'storm'",
        ),
        ({}, "body", "exactly one"),
    ],
)
def test_plan_bad_domain_requests(
    api: InProcess, request_body: dict, field: str, words: str
) -> None:
    r = api.post("/plan", json=request_body)
    assert r.status_code == 422, r.json()
    assert_schema("ErrorResponse", r.json())
    detail = next(d for d in r.json()["details"] if d["field"] == field)
    assert words in detail["reason"]
