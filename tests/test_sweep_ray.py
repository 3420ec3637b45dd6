"""The sweep runner's Ray executor (``bench/sweep.py``, ``--executor ray``) on a private
local Ray cluster: same rows as the local executor, a run past its budget is killed, and a
second sweep resumes from the file."""

from __future__ import annotations

import json
import os

import pytest

ray = pytest.importorskip(
    "ray",
    reason="Ray is an optional extra (pip install 'mrcussp[ray]'); the Ray executor test needs it",
)

from bench.sweep import Run, load_done, ray_session, run_sweep  # noqa: E402
from tests.procs import gone  # noqa: E402

T = "bench.sweep:selftest_sleep"
#: the whole test: two local Ray starts (~5 s each here) and a 3 s kill
pytestmark = pytest.mark.timeout(240)


def test_ray_sweep_runs_kills_and_resumes(tmp_path):
    out = tmp_path / "rows.jsonl"
    pidfile = tmp_path / "slow.pid"
    runs = [
        Run("fast-1", T, {"seconds": 0.0, "value": 1}, kill_after=60),
        Run("slow", T, {"seconds": 600.0, "pidfile": str(pidfile)}, kill_after=3.0),
        Run("bad", T, {"nonsense": 1}, kill_after=60),
        Run("where", "bench.sweep:selftest_where", {}, kill_after=60),
    ]
    assert not ray.is_initialized()
    try:
        done = run_sweep(runs, out, workers=2, executor="ray", progress=False)
        assert not ray.is_initialized()  # the sweep shut down the cluster it started
        assert done["fast-1"] == {
            "key": "fast-1",
            "ok": True,
            "seconds": done["fast-1"]["seconds"],
            "result": {"value": 1},
        }
        assert done["slow"]["ok"] is False and done["slow"]["killed"] is True
        # (how soon after its budget it is killed is bench/sweep_kill.py's to measure)
        assert gone(int(pidfile.read_text()), within=15.0), "the over-budget run still runs"
        assert done["bad"]["ok"] is False and "TypeError" in done["bad"]["error"]
        where = done["where"]["result"]
        assert where["node_ip"] == "127.0.0.1" and where["pid"] != os.getpid()
        lines = [json.loads(x) for x in out.read_text().splitlines()]
        assert len(lines) == 4 and {x["key"] for x in lines} == {r.key for r in runs}

        # resume on a cluster the caller started: nothing is run again, a new key is, and
        # the caller's cluster is left running
        with ray_session(num_cpus=2):
            more = [*runs, Run("fast-3", T, {"seconds": 0.0, "value": 3}, kill_after=60)]
            again = run_sweep(more, out, executor="ray", progress=False)
            assert ray.is_initialized()
        assert not ray.is_initialized()
        assert again["fast-3"]["result"] == {"value": 3}
        assert again["slow"] == done["slow"]  # the killed run is not retried
        assert len(out.read_text().splitlines()) == 5
        assert load_done(out).keys() == again.keys()
    finally:
        ray.shutdown()
