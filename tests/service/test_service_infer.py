"""``POST /infer``: online rounds fed back with their observation, offline simulation,
and every bad-input class, in process."""

from __future__ import annotations

from typing import Any

import pytest
from helpers_service import InProcess, assert_schema

from planner.builtin import load_builtin
from planner.cimop import cimop

DOMAIN = "salp-hardware"


def infer(api: InProcess, **body: Any) -> Any:
    r = api.post("/infer", json={"domain": {"name": DOMAIN}, **body})
    assert_schema("InferResponse" if r.status_code == 200 else "ErrorResponse", r.json())
    return r


def test_round_then_feed_back_the_observation(api: InProcess) -> None:
    detail = api.get(f"/domains/{DOMAIN}").json()
    slots = {lm["name"]: {tuple(s) for s in lm["slots"]} for lm in detail["landmarks"]}
    r = infer(api)
    assert r.status_code == 200
    first = r.json()
    assert first["mode"] == "round" and first["status"] == "planned" and first["entropy"] == 2
    assert first["groups"]
    for g in first["groups"]:
        assert len(g["slots"]) == g["team_size"]
        assert {tuple(s["cell"]) for s in g["slots"]} == slots[g["landmark"]]
        # the whole team is on its slots at sense_at
        for s in g["slots"]:
            path = first["paths"][s["robot"]]
            assert path[min(g["sense_at"], len(path) - 1)] == s["cell"]
        assert abs(sum(o["probability"] for o in g["outcomes"]) - 1) < 1e-9
    # the joint plan is collision-free: the validator agrees
    ends = [p[-1] for p in first["paths"]]
    v = api.post(
        "/validate",
        json={
            "problem": {"grid": detail["grid"], "starts": detail["starts"], "goals": ends},
            "paths": first["paths"],
        },
    )
    assert v.json()["valid"] is True, v.json()
    # the team observes: report the outcome's belief and ask again from where they stand
    g = first["groups"][0]
    outcome = g["outcomes"][0]
    r = infer(api, positions=ends, belief=outcome["belief"], observed=[g["landmark"]])
    nxt = r.json()
    if outcome["entropy"] == 0:
        assert nxt["status"] == "collapsed"
        assert nxt["inferred_context"] == outcome["observation"][0]
        ctx = next(c for c in detail["contexts"] if c["name"] == nxt["inferred_context"])
        assert nxt["order"] == ctx["order"]
    else:
        assert nxt["status"] == "planned" and nxt["entropy"] == outcome["entropy"]
        assert all(x["landmark"] != g["landmark"] for x in nxt["groups"])


@pytest.mark.parametrize("true_context", ["strong-current", "coral-sensitive", "nominal"])
def test_simulate_collapses_to_the_true_context(api: InProcess, true_context: str) -> None:
    r = infer(api, simulate={"true_context": true_context})
    assert r.status_code == 200
    body = r.json()
    assert body["mode"] == "simulate" and body["status"] == "collapsed"
    assert body["inferred_context"] == true_context and body["entropy"] == 0
    lib = cimop(load_builtin(DOMAIN), true_context)  # the library, called directly
    assert body["entropy_trace"] == list(lib.entropy_trace)
    assert body["cumulative_entropy"] == lib.cumulative_entropy
    assert body["paths"] == [[list(c) for c in p] for p in lib.paths]
    assert body["order"] == list(lib.order)


@pytest.mark.parametrize("algorithm", ["arvi", "saia"])
def test_simulate_baselines(api: InProcess, algorithm: str) -> None:
    r = infer(api, algorithm=algorithm, simulate={"true_context": "nominal", "seed": 1})
    assert r.status_code == 200 and r.json()["algorithm"] == algorithm
    body = r.json()
    if body["status"] == "collapsed":
        assert body["inferred_context"] == "nominal"  # never a wrong context


def test_collapsed_belief_answers_at_once(api: InProcess) -> None:
    r = infer(api, belief={"nominal": 1.0})
    assert r.json()["status"] == "collapsed" and r.json()["inferred_context"] == "nominal"


@pytest.mark.parametrize(
    "extra,field,words",
    [
        ({"belief": {"calm": 1.0}}, "body.belief.calm", "unknown context 'calm'"),
        ({"belief": {"nominal": 0.0}}, "body.belief", "probability 0"),
        ({"observed": ["moon"]}, "body.observed.0", "unknown landmark 'moon'"),
        ({"positions": [[0, 0], [0, 0]]}, "body.positions.1", "duplicate position"),
        ({"positions": [[99, 0]]}, "body.positions.0", "outside"),
        ({"simulate": {"true_context": "calm"}}, "body.simulate.true_context", "unknown context"),
        ({"simulate": {"true_context": "nominal"}, "observed": ["cave"]}, "body.simulate", "prior"),
        ({"algorithm": "oracle"}, "body.algorithm", "Input should be"),
    ],
)
def test_infer_bad_input(api: InProcess, extra: dict[str, Any], field: str, words: str) -> None:
    r = infer(api, **extra)
    assert r.status_code == 422, r.json()
    detail = next(d for d in r.json()["details"] if d["field"] == field)
    assert words in detail["reason"], detail


def test_infer_obstacle_and_unknown_domain(api: InProcess) -> None:
    grid = api.get(f"/domains/{DOMAIN}").json()["grid"]
    blocked = next([x, y] for y, row in enumerate(grid) for x, ch in enumerate(row) if ch == "@")
    r = infer(api, positions=[blocked])
    assert r.status_code == 422
    assert "on an obstacle" in r.json()["details"][0]["reason"]
    r = api.post("/infer", json={"domain": {"name": "atlantis"}})
    assert r.status_code == 422 and r.json()["details"][0]["field"] == "body.domain.name"
