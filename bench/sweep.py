"""A resumable sweep runner: one spawned process per run, killed at its budget.

A sweep is a list of :class:`Run` (a unique ``key``, an importable ``module:function`` and
its keyword arguments, and a kill deadline in seconds). :func:`run_sweep` executes them on
the local cores (``workers`` processes at a time, ``spawn`` start method, so nothing leaks
between runs) and appends one JSON object per finished run to ``out`` (JSON lines)::

    {"key": ..., "ok": true, "seconds": 1.23, "result": {...}}          # the function's dict
    {"key": ..., "ok": false, "killed": true, "seconds": 10.5}          # past its deadline
    {"key": ..., "ok": false, "error": "ValueError: ..."}               # it raised

Re-running with the same ``out`` skips every key already in the file (resume). A run that
exceeds ``kill_after`` seconds is terminated (SIGTERM, then SIGKILL after one second); the
planners' own budgets should normally stop them first, the kill is the hard guarantee.

``executor="ray"`` is accepted by the command lines but not implemented: it raises
:class:`NotImplementedError` (see ``docs/results.md``).
"""

from __future__ import annotations

import importlib
import json
import multiprocessing as mp
import os
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class Run:
    key: str
    target: str  #: ``"package.module:function"``; called as ``function(**kwargs) -> dict``
    kwargs: dict[str, Any] = field(default_factory=dict)
    kill_after: float = 60.0


def _child(conn: Connection, target: str, kwargs: dict[str, Any]) -> None:
    t0 = time.perf_counter()
    try:
        mod, fn = target.split(":")
        func: Callable[..., dict[str, Any]] = getattr(importlib.import_module(mod), fn)
        res = func(**kwargs)
        conn.send({"ok": True, "seconds": time.perf_counter() - t0, "result": res})
    except BaseException as exc:  # reported, never raised across the process boundary
        conn.send(
            {
                "ok": False,
                "seconds": time.perf_counter() - t0,
                "error": f"{type(exc).__name__}: {exc}",
                "trace": traceback.format_exc(limit=5),
            }
        )
    finally:
        conn.close()


def load_done(out: Path) -> dict[str, dict[str, Any]]:
    """Rows already in ``out`` by key (the last one wins)."""
    done: dict[str, dict[str, Any]] = {}
    if out.exists():
        for line in out.read_text().splitlines():
            line = line.strip()
            if line:
                row = json.loads(line)
                done[row["key"]] = row
    return done


def run_sweep(
    runs: Sequence[Run],
    out: Path,
    *,
    workers: int | None = None,
    executor: str = "local",
    progress: bool = True,
    label: str = "",
) -> dict[str, dict[str, Any]]:
    """Run every ``runs`` entry not yet in ``out``; return all rows (old and new) by key."""
    if executor == "ray":
        raise NotImplementedError("--executor ray is not implemented; use the local executor")
    if executor != "local":
        raise ValueError(f"unknown executor {executor!r}")
    out.parent.mkdir(parents=True, exist_ok=True)
    done = load_done(out)
    todo = [r for r in runs if r.key not in done]
    n_total, n_skip = len(runs), len(runs) - len(todo)
    nw = max(1, workers if workers is not None else (os.cpu_count() or 1))
    ctx = mp.get_context("spawn")
    active: list[tuple[Run, Any, Connection, float]] = []
    finished = n_skip
    t_start = time.monotonic()
    if progress and n_skip:
        print(f"[{label}] resuming: {n_skip}/{n_total} runs already in {out}", file=sys.stderr)
    with out.open("a") as fh:

        def record(run: Run, row: dict[str, Any]) -> None:
            nonlocal finished
            row = {"key": run.key, **row}
            if row.get("ok"):
                row.pop("trace", None)
            fh.write(json.dumps(row) + "\n")
            fh.flush()
            done[run.key] = row
            finished += 1
            if progress:
                state = "ok" if row.get("ok") else ("killed" if row.get("killed") else "error")
                el = time.monotonic() - t_start
                bar = "#" * int(30 * finished / max(n_total, 1))
                print(
                    f"[{label}] [{bar:<30}] {finished}/{n_total} {el:7.1f}s"
                    f"  {run.key}: {state} {row.get('seconds', 0.0):.2f}s",
                    file=sys.stderr,
                    flush=True,
                )

        queue = list(todo)
        while queue or active:
            while queue and len(active) < nw:
                run = queue.pop(0)
                parent, child = ctx.Pipe(duplex=False)
                proc = ctx.Process(target=_child, args=(child, run.target, run.kwargs))
                proc.start()
                child.close()
                active.append((run, proc, parent, time.monotonic()))
            time.sleep(0.02)
            still = []
            for run, proc, conn, t0 in active:
                if conn.poll():
                    try:
                        row = conn.recv()
                    except EOFError:
                        row = {"ok": False, "error": "worker died", "seconds": 0.0}
                    proc.join(5)
                    conn.close()
                    record(run, row)
                elif not proc.is_alive():
                    conn.close()
                    record(run, {"ok": False, "error": f"exit code {proc.exitcode}"})
                elif time.monotonic() - t0 > run.kill_after:
                    proc.terminate()
                    proc.join(1.0)
                    if proc.is_alive():
                        proc.kill()
                        proc.join()
                    conn.close()
                    record(run, {"ok": False, "killed": True, "seconds": time.monotonic() - t0})
                else:
                    still.append((run, proc, conn, t0))
            active = still
    return done


def selftest_sleep(seconds: float, value: int = 0) -> dict[str, Any]:
    """A run for the sweep's own tests: sleep, then return ``value``."""
    time.sleep(seconds)
    return {"value": value}
