"""A pool of ``spawn`` solver processes with admission control and worker reclamation.

Each worker is a one-process :class:`ProcessPoolExecutor`, so a solve that overruns its
wall-clock allowance can be stopped by killing exactly its process; a fresh worker is
spawned and warmed up in the background to take its place. Requests wait for an idle
worker in FIFO order; when ``queue_limit`` requests already wait, :class:`Overloaded` is
raised at once (the service answers 503 with Retry-After) instead of queueing forever.
"""

from __future__ import annotations

import asyncio
import logging
import multiprocessing
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

from service import worker as worker_mod

log = logging.getLogger("service.pool")
T = TypeVar("T")


class Overloaded(Exception):
    """Every worker is busy and the wait queue is full."""


class WorkerTimeout(Exception):
    """A job outlived its wall-clock allowance; its worker was killed and replaced."""


class WorkerCrashed(Exception):
    """The worker process died during the job; it was replaced."""


class PoolClosed(Exception):
    """The pool is shutting down."""


class _Worker:
    _ids = 0

    def __init__(self) -> None:
        _Worker._ids += 1
        self.id = _Worker._ids
        self.executor = ProcessPoolExecutor(
            max_workers=1,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=worker_mod.init,
        )
        self.pid: int | None = None

    def kill(self) -> None:
        """Kill the process at once (whatever it is doing) and drop the executor."""
        procs = list((getattr(self.executor, "_processes", None) or {}).values())
        for p in procs:
            try:
                p.kill()
            except Exception:  # already gone
                pass
        self.executor.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            p.join(timeout=2)


class SolverPool:
    def __init__(self, size: int, queue_limit: int) -> None:
        self.size = size
        self.queue_limit = queue_limit
        self._idle: asyncio.Queue[_Worker] = asyncio.Queue()
        self._all: set[_Worker] = set()
        self._tasks: set[asyncio.Task[None]] = set()
        self.waiting = 0
        self.busy = 0
        self.restarts = 0
        self.rejected = 0
        self.ready = False
        self.closing = False

    # -- life cycle -----------------------------------------------------------------------
    async def start(self) -> None:
        """Spawn every worker and wait until each has imported the planner."""
        await asyncio.gather(*(self._spawn() for _ in range(self.size)))
        self.ready = True

    async def _spawn(self) -> None:
        w = _Worker()
        self._all.add(w)
        loop = asyncio.get_running_loop()
        try:
            w.pid = await loop.run_in_executor(w.executor, worker_mod.ping)
        except Exception:
            log.exception("worker failed to start", extra={"worker": w.id})
            self._all.discard(w)
            w.kill()
            raise
        if self.closing:
            self._all.discard(w)
            w.kill()
            return
        log.info("worker ready", extra={"worker": w.id, "pid": w.pid})
        self._idle.put_nowait(w)

    def _replace(self, w: _Worker) -> None:
        self._all.discard(w)
        w.kill()
        self.restarts += 1
        if self.closing:
            return
        task = asyncio.get_running_loop().create_task(self._spawn_quietly())
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    async def _spawn_quietly(self) -> None:
        try:
            await self._spawn()
        except Exception:  # logged in _spawn; capacity stays reduced
            pass

    async def close(self, grace: float) -> None:
        """Let running jobs finish for up to ``grace`` seconds, then kill every worker."""
        self.closing = True
        self.ready = False
        deadline = time.monotonic() + grace
        while self.busy and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        for t in list(self._tasks):
            t.cancel()
        for w in list(self._all):
            await asyncio.to_thread(self._stop, w)
        self._all.clear()

    @staticmethod
    def _stop(w: _Worker) -> None:
        w.kill()

    # -- jobs -----------------------------------------------------------------------------
    @property
    def idle(self) -> int:
        return self._idle.qsize()

    async def run(self, fn: Callable[..., T], *args: Any, timeout: float) -> T:
        """Run ``fn(*args)`` in a worker; past ``timeout`` seconds the worker is reclaimed."""
        if self.closing:
            raise PoolClosed("the service is shutting down")
        if self._idle.empty() and self.waiting >= self.queue_limit:
            self.rejected += 1
            raise Overloaded(f"all {self.size} workers are busy and {self.waiting} requests wait")
        self.waiting += 1
        try:
            w = await self._idle.get()
        finally:
            self.waiting -= 1
        if self.closing:
            self._idle.put_nowait(w)
            raise PoolClosed("the service is shutting down")
        self.busy += 1
        keep = True
        loop = asyncio.get_running_loop()
        fut = loop.run_in_executor(w.executor, fn, *args)
        try:
            return await asyncio.wait_for(fut, timeout)
        except TimeoutError:
            keep = False
            log.warning("job overran its allowance; killing worker", extra={"worker": w.id})
            raise WorkerTimeout(f"job exceeded {timeout:.3g} s") from None
        except BrokenProcessPool:
            keep = False
            log.error("worker died", extra={"worker": w.id})
            raise WorkerCrashed("the solver process died") from None
        except asyncio.CancelledError:
            keep = fut.done()  # a job still running would block the next one: reclaim
            raise
        finally:
            self.busy -= 1
            if keep:
                self._idle.put_nowait(w)
            else:
                self._replace(w)
