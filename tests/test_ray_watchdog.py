"""A private Ray cluster dies with the process that started it, even by ``kill -9``
(``service/ray_cluster.py``'s watchdog): without it the raylet's two agents outlive it."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip(
    "ray", reason="Ray is an optional extra (pip install 'mrcussp[ray]'); this test needs it"
)

from service.ray_cluster import descendants, same_process  # noqa: E402
from tests.procs import gone  # noqa: E402

pytestmark = [
    pytest.mark.timeout(180),
    pytest.mark.skipif(not os.path.isdir("/proc"), reason="the watchdog needs /proc (Linux)"),
]
ROOT = Path(__file__).resolve().parents[1]
DRIVER = """
import sys, time
from service.ray_cluster import ray_session
with ray_session(num_cpus=1) as ray:
    print("ready", flush=True)
    time.sleep(600)
"""


def _names(pids: dict[int, int]) -> dict[int, str]:
    out = {}
    for p in pids:
        try:
            raw = Path(f"/proc/{p}/cmdline").read_bytes()
        except OSError:
            continue
        out[p] = raw.split(b"\0")[0].decode(errors="replace")
    return out


def test_kill_9_of_the_driver_leaves_no_ray_process() -> None:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(
        [sys.executable, "-c", DRIVER], cwd=ROOT, env=env, stdout=subprocess.PIPE, text=True
    )
    tree: dict[int, int] = {}
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(0.5)
        tree = descendants(proc.pid)
        names = _names(tree)
        # what is watched: the raylet's agents and the watchdog among them
        assert any("DashboardAgent" in n for n in names.values()), names
        assert any("raylet" in n for n in names.values()), names
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        left = {p: n for p, n in _names(tree).items() if not gone(p, 30)}
        assert not left, f"outlived the driver: {left}"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
        for p, start in tree.items():  # nothing of ours stays behind, whatever failed
            if same_process(p, start):
                os.kill(p, signal.SIGKILL)
