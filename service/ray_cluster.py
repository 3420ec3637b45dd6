"""Starting or joining a Ray cluster, for the sweep runner (``bench/sweep.py``) and the
service's Ray solver pool (``service/ray_pool.py``): one place that knows how to keep a
private local cluster on 127.0.0.1 and how to ship this checkout to a remote one.

Ray is an optional extra (``pip install 'mrcussp[ray]'``); :func:`import_ray` says so in
one line when it is missing.

A private cluster dies with the process that started it, even by ``kill -9``: Ray's own
processes share the driver's fate, but the raylet's two agents (``ray::DashboardAgent``,
``ray::RuntimeEnvAgent``, Ray 2.x) log "Raylet is dead" and then hang. So a watchdog
process (:func:`watchdog_main`) is started with the cluster: it knows the processes
``ray.init`` started (pid and start time, so a reused pid is never hit) and the read end of a
pipe only the driver writes to; when the pipe closes (the driver exited, however) it gives
them :data:`WATCHDOG_GRACE` seconds, then SIGKILLs those still there. Linux only (``/proc``);
elsewhere there is no watchdog.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
#: not shipped to a remote Ray cluster with the code (``runtime_env`` working_dir)
RAY_EXCLUDES = [
    ".git",
    ".venv",
    ".hypothesis",
    ".mypy_cache",
    ".ruff_cache",
    ".pytest_cache",
    "__pycache__",
    "*.egg-info",
    "bench/results",
    "demo-output",
    "docs",
]
#: object store of the private local cluster: rows and plans are small, the machine shared
LOCAL_OBJECT_STORE_BYTES = 256 * 1024 * 1024


def import_ray(needs: str = "this") -> Any:
    """The ``ray`` module, or a one-line RuntimeError naming the extra to install."""
    try:
        import ray
    except ImportError as exc:
        raise RuntimeError(
            f"{needs} needs Ray, an optional extra: pip install 'mrcussp[ray]'"
            " (or .venv/bin/pip install 'ray>=2.9')"
        ) from exc
    return ray


@contextmanager
def ray_session(
    address: str | None = None, num_cpus: int | None = None, needs: str = "this"
) -> Iterator[Any]:
    """The ``ray`` module, connected to a cluster; shuts down only a cluster it started.

    * Ray already initialised in this process (e.g. by the caller, with its own settings):
      it is used as it is, and left running.
    * ``address`` (``"host:port"`` of a running cluster's head, or ``"auto"``): join it as a
      driver (not through Ray Client: both users run streaming generators, which it lacks)
      and ship this repository's code with the job (``runtime_env`` working_dir, without
      :data:`RAY_EXCLUDES`); the cluster's Python needs the project's dependencies.
    * otherwise: start a private local cluster with ``num_cpus`` CPUs (default: all cores)
      that listens on 127.0.0.1 only, without the dashboard and with a small object store;
      its workers import the code from this checkout. The session checks the node address
      and refuses to run on any other.

    Ray normally advertises and binds the machine's network address and rewrites a
    loopback address to it; with ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`` (read by Ray when
    it is imported; set here around ``ray.init`` for the processes it starts, and for a
    ``ray`` imported earlier) it keeps the loopback address. That is done for the private
    cluster and for an ``address`` on 127.0.0.1 / localhost / ::1.
    """
    ray = import_ray(needs)
    if ray.is_initialized():
        yield ray
        return
    if address is not None:
        host = address.rsplit(":", 1)[0].strip("[]")
        with _loopback(host in ("127.0.0.1", "localhost", "::1")):
            ray.init(
                address=address,
                runtime_env={"working_dir": str(ROOT), "excludes": RAY_EXCLUDES},
                log_to_driver=False,
                logging_level="warning",
            )
    else:
        pythonpath = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)
        before = descendants(os.getpid())
        with _loopback(True):
            ray.init(
                num_cpus=num_cpus or os.cpu_count() or 1,
                include_dashboard=False,
                _node_ip_address="127.0.0.1",
                object_store_memory=LOCAL_OBJECT_STORE_BYTES,
                runtime_env={"env_vars": {"PYTHONPATH": pythonpath}},
                log_to_driver=False,
                logging_level="warning",
            )
        ray_started = {p: t for p, t in descendants(os.getpid()).items() if p not in before}
        node_ip = ray.util.get_node_ip_address()
        if node_ip != "127.0.0.1":
            ray.shutdown()
            raise RuntimeError(
                f"the local Ray cluster came up on {node_ip}, not on 127.0.0.1 only; start a"
                " cluster yourself and pass its address"
            )
    dog = start_watchdog(ray_started) if address is None else None
    try:
        yield ray
    finally:
        ray.shutdown()
        if dog is not None:
            stop_watchdog(dog)


@contextmanager
def _loopback(on: bool) -> Iterator[None]:
    """Keep Ray on the loopback address while it starts or connects (see ray_session)."""
    if not on:
        yield
        return
    key = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"
    old_env = os.environ.get(key)
    os.environ[key] = "0"
    ray_constants: Any
    try:  # the same switch for a ``ray`` imported before the variable was set
        from ray._private import ray_constants
    except ImportError:  # pragma: no cover - layout of another Ray version
        ray_constants = None
    old_const = getattr(ray_constants, "ENABLE_RAY_CLUSTER", None)
    if ray_constants is not None:
        ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        yield
    finally:
        if old_env is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = old_env
        if ray_constants is not None:
            ray_constants.ENABLE_RAY_CLUSTER = old_const


# -- the watchdog of a private cluster ------------------------------------------------------
WATCHDOG_GRACE = 2.0  #: seconds Ray's own processes get to exit after the driver


def _proc_stat(pid: int) -> tuple[int, int] | None:
    """``(ppid, start time in clock ticks)`` of ``pid`` from ``/proc``, or None."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            raw = fh.read()
    except OSError:
        return None
    fields = raw[raw.rfind(b")") + 2 :].split()  # after "pid (comm) "
    return int(fields[1]), int(fields[19])


def descendants(root: int) -> dict[int, int]:
    """Every live descendant of ``root``: pid -> start time ({} without ``/proc``)."""
    try:
        pids = [int(d) for d in os.listdir("/proc") if d.isdigit()]
    except OSError:
        return {}
    info = {p: st for p in pids if (st := _proc_stat(p)) is not None}
    out: dict[int, int] = {}
    frontier = [root]
    while frontier:
        parent = frontier.pop()
        for p, (ppid, start) in info.items():
            if ppid == parent and p not in out:
                out[p] = start
                frontier.append(p)
    return out


def start_watchdog(procs: dict[int, int]) -> subprocess.Popen[bytes] | None:
    """A watchdog of ``procs`` (pid -> start time) that outlives this process."""
    if not procs or not os.path.isdir("/proc"):
        return None
    arg = ",".join(f"{p}:{t}" for p, t in procs.items())
    code = "from service.ray_cluster import watchdog_main; watchdog_main()"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p))  # fmt: skip
    return subprocess.Popen(
        [sys.executable, "-c", code, arg],
        stdin=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        env=env,
        start_new_session=True,  # a Ctrl-C of the driver's terminal is the driver's
    )


def stop_watchdog(dog: subprocess.Popen[bytes]) -> None:
    """Close the pipe (the cluster is shut down): the watchdog reaps what is left, exits."""
    if dog.stdin is not None:
        with suppress(OSError):
            dog.stdin.close()
    try:
        dog.wait(WATCHDOG_GRACE + 10)
    except subprocess.TimeoutExpired:
        dog.kill()
        dog.wait(5)


def watchdog_main() -> None:
    """The watchdog: wait for EOF on stdin, then SIGKILL the listed processes (argv[1],
    ``pid:start,...``) that are still the same processes after :data:`WATCHDOG_GRACE`."""
    procs = {int(p): int(t) for p, t in (x.split(":") for x in sys.argv[1].split(",") if x)}
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    while sys.stdin.buffer.read(4096):
        pass
    end = time.monotonic() + WATCHDOG_GRACE
    while time.monotonic() < end and any(same_process(p, t) for p, t in procs.items()):
        time.sleep(0.1)
    for p, t in procs.items():
        if same_process(p, t):
            with suppress(OSError):
                os.kill(p, signal.SIGKILL)


def same_process(pid: int, start: int) -> bool:
    """Is ``pid`` alive and the process that started at ``start`` (not a reused pid)?"""
    st = _proc_stat(pid)
    return st is not None and st[1] == start and not _zombie(pid)


def _zombie(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            raw = fh.read()
    except OSError:
        return True
    return raw[raw.rfind(b")") + 2 : raw.rfind(b")") + 3] == b"Z"
