"""Every route behind its role, a mission owned by its token, and one ``Last-Event-ID`` rule.

- The gate derives a route's role from its method and path (``service.auth.required_role``);
  these tests walk *every* route the app serves, so a router added without thinking of
  authentication is caught: unauthenticated it is 401 unless it is on the short list of
  open routes, and a viewer is 403 wherever it would change state.
- The token's name is the mission's owner, as ``GET /missions/{id}`` shows it.
- ``Last-Event-ID`` has one rule (``service.security_gate.event_id``): the gate answers 422
  with it, and the events route reads the header with it (it used to fall back to "from the
  start" on anything it did not like).
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from starlette.routing import Route

from service import security_gate
from service.auth import TokenTable
from service.security_gate import event_id
from tests.security.helpers_security import settings
from tests.service.helpers_service import VIEWER, InProcess, bearer, in_process, make_settings

ALICE = "alice-token-0123456789abcdef"
TOKENS = f"alice operator {ALICE}\nwatch viewer {VIEWER}\n"
#: the routes anyone may reach; a new one must be added here on purpose
OPEN = {
    ("GET", "/healthz"),
    ("GET", "/readyz"),
    ("GET", "/"),
    ("HEAD", "/"),
    ("GET", "/dashboard/static/x"),
    ("HEAD", "/dashboard/static/x"),
    ("POST", "/auth/login"),
    ("POST", "/auth/logout"),
    ("GET", "/auth/whoami"),
}
READS = {"GET", "HEAD", "OPTIONS"}


@pytest.fixture(scope="module")
def anon() -> Iterator[InProcess]:
    with in_process(make_settings(), token=None) as c:
        yield c


def _walk(rs: list[Any]) -> Iterator[Route]:
    for r in rs:
        if isinstance(r, Route):
            yield r
        inner = getattr(r, "original_router", None)  # an included router (no prefixes here)
        if inner is not None:
            yield from _walk(inner.routes)


def routes(app: Any) -> list[tuple[str, str]]:
    """Every (method, concrete path) the app serves, path parameters set to ``x``; checked
    against the OpenAPI document, so that no included router is missed."""
    out = []
    for r in _walk(app.routes):
        path = re.sub(r"\{[^}]+\}", "x", r.path)
        out += [(m, path) for m in sorted(r.methods or ())]
    documented = {
        (m.upper(), re.sub(r"\{[^}]+\}", "x", p))
        for p, ops in app.openapi()["paths"].items()
        for m in ops
    }
    assert documented <= set(out), documented - set(out)
    return out


def test_every_route_is_closed_to_anonymous_callers_but_the_open_few(anon: InProcess) -> None:
    served = routes(anon.app)
    assert len(served) > 20 and OPEN <= set(served)
    for method, path in served:
        r = anon.request(method, path)
        if (method, path) in OPEN:
            assert r.status_code != 401, (method, path)
        else:
            assert r.status_code == 401, (method, path, r.status_code, r.text[:200])
            assert r.headers["www-authenticate"].startswith("Bearer")


def test_a_viewer_changes_nothing_anywhere(anon: InProcess) -> None:
    for method, path in routes(anon.app):
        if method in READS or (method, path) in OPEN:
            continue
        r = anon.request(method, path, headers=bearer(VIEWER))
        assert r.status_code == 403, (method, path, r.status_code, r.text[:200])
        assert r.json()["error"] == "forbidden"


def test_the_token_name_is_the_missions_owner(tmp_path: Path) -> None:
    tokens = TokenTable.parse(TOKENS, "test tokens")
    with in_process(settings(tmp_path / "m.db"), token=ALICE, tokens=tokens) as c:
        r = c.post("/missions", json={"id": "a1", "domain": "salp-hardware", "robots": 1})
        assert r.status_code == 201, r.text
        assert r.json()["owner"] == "alice"
        got = c.get("/missions/a1", headers=bearer(VIEWER))  # whoever reads it
        assert got.status_code == 200 and got.json()["owner"] == "alice"
        assert c.get("/missions").json()["missions"][0]["owner"] == "alice"
        assert c.request("DELETE", "/missions/a1").status_code == 200
        assert c.get("/missions/a1").json()["owner"] == "alice"  # finished: read back


@pytest.mark.parametrize(
    ("value", "after"), [(None, 0), ("", 0), ("0", 0), ("7", 7), ("9" * 18, 10**18 - 1)]
)
def test_an_event_id_is_a_short_decimal(value: str | None, after: int) -> None:
    assert event_id(value) == after


@pytest.mark.parametrize("value", ["9" * 19, "12abc", "-1", " 1", "1.0", "١٢"])
def test_anything_else_is_refused(value: str) -> None:
    with pytest.raises(ValueError, match="is not an event id"):
        event_id(value)


def test_the_events_route_reads_the_header_by_the_gates_rule(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    with in_process(settings(tmp_path / "m.db")) as c:
        assert c.post("/missions", json={"id": "e1", "domain": "salp-hardware"}).status_code == 201
        c.request("DELETE", "/missions/e1")  # finished: its stream replays its log and ends
        ids = [int(i) for i in re.findall(r"^id: (\d+)$", c.get("/missions/e1/events").text, re.M)]
        assert len(ids) >= 2
        tail = c.get("/missions/e1/events", headers={"Last-Event-ID": str(ids[0])}).text
        assert [int(i) for i in re.findall(r"^id: (\d+)$", tail, re.M)] == ids[1:]
        gate = c.get("/missions/e1/events", headers={"Last-Event-ID": "12abc"})
        assert gate.status_code == 422
        # past the gate (its header check off), the route refuses the same id the same way
        monkeypatch.setattr(security_gate, "NUMERIC_HEADERS", {})
        route = c.get("/missions/e1/events", headers={"Last-Event-ID": "12abc"})
        assert route.status_code == 422, route.text[:200]
        assert route.json()["details"] == gate.json()["details"]
