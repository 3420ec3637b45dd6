"""``mrcussp serve`` is registered, settings can be overridden per app, and the load
benchmark runs end to end (briefly; no timing is asserted)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from helpers_service import REEF, ROOT, in_process, make_settings

from service.deps import get_settings


def test_serve_is_a_cli_command() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "mrcussp.cli", "serve", "--help"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    ).stdout
    assert "--host" in out and "--port" in out


def test_settings_dependency_override() -> None:
    with in_process(make_settings()) as api:
        api.app.dependency_overrides[get_settings] = lambda: make_settings(max_time_limit=0.5)
        try:
            body = api.post("/plan", json={"problem": REEF, "time_limit": 30}).json()
            assert body["time_limit"] == 0.5
            assert api.get("/healthz").json()["limits"]["max_time_limit"] == 0.5
        finally:
            api.app.dependency_overrides.clear()


def test_load_benchmark_smoke(tmp_path: Path) -> None:
    subprocess.run(
        [
            sys.executable,
            "-m",
            "bench.load_service",
            "--duration",
            "1",
            "--reps",
            "5",
            "--workers",
            "1",
            "--out",
            str(tmp_path),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    (result,) = tmp_path.glob("load_service-*.json")
    data = json.loads(result.read_text())
    assert data["load"]["requests_ok"] > 0 and data["load"]["healthz_samples"] > 0
    assert set(data["overhead"]) >= {"direct_lcbs_p50_ms", "service_plan_p50_ms", "overhead_p50_ms"}
    assert set(data["load"]["status_codes"]) <= {"200", "503"}
