"""``POST /infer`` and ``POST /plan`` with an inline domain instead of a built-in name."""

from __future__ import annotations

from typing import Any

import pytest
from helpers_service import InProcess, assert_schema

from tests.test_domain_inline import tiny


def infer(api: InProcess, domain: dict[str, Any], **body: Any) -> Any:
    r = api.post("/infer", json={"domain": domain, **body})
    assert_schema("InferResponse" if r.status_code == 200 else "ErrorResponse", r.json())
    return r


@pytest.mark.parametrize("true_context", ["calm", "storm", "fog"])
def test_inline_domain_simulate_infers_the_true_context(api: InProcess, true_context: str) -> None:
    r = infer(api, {"inline": tiny()}, simulate={"true_context": true_context})
    assert r.status_code == 200, r.json()
    out = r.json()
    assert out["mode"] == "simulate" and out["status"] == "collapsed"
    assert out["inferred_context"] == true_context and out["entropy"] == 0
    assert out["order"] == {"calm": ["time", "risk"]}.get(true_context, ["risk", "time"])
    assert [o["landmark"] for o in out["observations"]] == ["tower"]


def test_inline_domain_round(api: InProcess) -> None:
    r = infer(api, {"inline": tiny(), "robots": 2})
    assert r.status_code == 200, r.json()
    out = r.json()
    assert out["status"] == "planned" and out["entropy"] == 2
    (g,) = out["groups"]
    assert g["landmark"] == "tower"
    assert sorted(tuple(s["cell"]) for s in g["slots"]) == [(3, 2), (4, 2)]


def test_malformed_inline_domain_is_422_naming_the_field(api: InProcess) -> None:
    bad = tiny()
    bad["map"]["rows"][1] = ".@@.."
    r = infer(api, {"inline": bad}, simulate={"true_context": "calm"})
    assert r.status_code == 422
    (d,) = r.json()["details"]
    assert d["field"] == "body.domain.inline"
    assert "row 1 has 5 cells, expected 6" in d["reason"]

    bad = tiny()
    bad["landmarks"][0]["slots"] = [[0, 0], [0, -1]]
    bad["landmarks"][0]["cell"] = [1, 2]
    r = infer(api, {"inline": bad})
    assert r.status_code == 422
    assert "slot (x=1, y=1) is on an obstacle" in r.json()["details"][0]["reason"]

    bad = tiny()
    bad["map"] = "../../etc/passwd"
    r = infer(api, {"inline": bad})
    assert r.status_code == 422 and "not allowed" in r.json()["message"]

    bad = tiny()
    bad["objectives"][0]["values"] = "nope"
    r = infer(api, {"inline": bad})
    assert r.status_code == 422 and r.json()["details"][0]["field"] == "body.domain.inline"


def test_name_and_inline_are_exclusive(api: InProcess) -> None:
    for domain in ({}, {"name": "salp", "inline": tiny()}):
        r = infer(api, domain)
        assert r.status_code == 422
        assert r.json()["details"][0]["field"] == "body.domain"
        assert "exactly one of 'name'" in r.json()["message"]


def test_inline_domain_too_large_is_422(api: InProcess) -> None:
    big = tiny()
    big["map"]["rows"] = ["." * 2000]
    r = infer(api, {"inline": big})
    assert r.status_code == 422
    assert r.json()["details"][0]["field"] == "body.domain.inline.map.rows"


def test_plan_with_inline_domain(api: InProcess) -> None:
    r = api.post("/plan", json={"domain": {"inline": tiny()}, "context": "storm"})
    assert r.status_code == 200, r.json()
    out = r.json()
    assert out["status"] == "optimal" and out["order_names"] == ["risk", "time"]
    assert [p[-1] for p in out["paths"]] == [[5, 0], [5, 3]]
    bad = tiny()
    bad["robots"]["starts"] = [[1, 1], [0, 3]]
    r = api.post("/plan", json={"domain": {"inline": bad}})
    assert r.status_code == 422
    assert r.json()["details"][0]["field"] == "body.domain.inline"
    assert "obstacle" in r.json()["details"][0]["reason"]
