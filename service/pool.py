"""A pool of solver worker processes with per-request time budgets.

Solver work runs in separate processes (IPOPT solves in parallel threads are known to crash in
CasADi; processes also let a runaway request be stopped).  Each worker handles one request at a
time.  A request waits for an idle worker (at most ``max_queue`` requests wait; beyond that the pool
is *saturated* and the caller answers 503), then runs with a hard deadline: past it the worker is
killed and replaced, and the caller answers 504.  A worker that dies mid-request is replaced too.
"""

from __future__ import annotations

import asyncio
import contextlib
import multiprocessing as mp
import os
import threading
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any


class PoolSaturated(Exception):
    """Every worker is busy and the waiting queue is full."""


class PoolTimeout(Exception):
    """The request ran past its time budget; its worker was replaced."""


class WorkerDied(Exception):
    """The worker process died while handling the request; it was replaced."""


def _worker_main(conn: Connection, warm: bool) -> None:  # pragma: no cover - runs in a child process
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from . import worker

    worker.serve(conn, warm)


@dataclass
class _Worker:
    process: Any
    conn: Connection
    ready: bool = False


class WorkerPool:
    """``size`` worker processes, ``max_queue`` waiting requests, hard kill ``grace_s`` after the
    budget (the solver's own budget ends first and answers cleanly in the common case)."""

    def __init__(self, size: int = 2, max_queue: int = 8, grace_s: float = 1.0, warm: bool = True) -> None:
        self.size = max(1, size)
        self.max_queue = max(0, max_queue)
        self.grace_s = grace_s
        self.warm = warm
        self._ctx = mp.get_context("spawn")
        self._idle: asyncio.Queue[_Worker] | None = None
        self._workers: list[_Worker] = []
        self._waiting = 0
        self._busy = 0
        self._lock = threading.Lock()
        self.replaced = 0

    # ------------------------------------------------------------------ lifecycle
    def _spawn(self) -> _Worker:
        parent, child = self._ctx.Pipe()
        proc = self._ctx.Process(target=_worker_main, args=(child, self.warm), daemon=True)
        proc.start()
        child.close()
        return _Worker(proc, parent)

    async def start(self) -> None:
        self._idle = asyncio.Queue()
        loop = asyncio.get_running_loop()
        workers = [self._spawn() for _ in range(self.size)]
        for w in workers:
            await loop.run_in_executor(None, self._await_ready, w)
            self._workers.append(w)
            self._idle.put_nowait(w)

    def _await_ready(self, w: _Worker, timeout: float = 120.0) -> None:
        if w.conn.poll(timeout):
            try:
                msg = w.conn.recv()
                w.ready = msg == ("ready",)
            except (EOFError, OSError):
                w.ready = False

    async def stop(self) -> None:
        for w in self._workers:
            with contextlib.suppress(Exception):
                w.conn.send(None)
        for w in self._workers:
            w.process.join(timeout=2)
            if w.process.is_alive():
                w.process.kill()
        self._workers.clear()

    # ------------------------------------------------------------------ state
    @property
    def alive(self) -> bool:
        return bool(self._workers) and all(w.process.is_alive() and w.ready for w in self._workers)

    @property
    def busy(self) -> int:
        return self._busy

    @property
    def waiting(self) -> int:
        return self._waiting

    def _replace(self, w: _Worker) -> _Worker:
        with contextlib.suppress(Exception):
            w.process.kill()
        w.process.join(timeout=5)
        new = self._spawn()
        self._await_ready(new)
        with self._lock:
            self._workers = [new if x is w else x for x in self._workers]
            self.replaced += 1
        return new

    # ------------------------------------------------------------------ requests
    async def run(self, operation: str, payload: str, budget_s: float) -> tuple:
        """Run one operation in a worker; returns the worker's reply tuple.

        Raises PoolSaturated, PoolTimeout or WorkerDied."""
        assert self._idle is not None, "pool not started"
        if self._idle.empty() and self._waiting >= self.max_queue:
            raise PoolSaturated()
        deadline = time.monotonic() + budget_s + self.grace_s
        self._waiting += 1
        try:
            w = await asyncio.wait_for(self._idle.get(), timeout=max(0.0, deadline - time.monotonic()))
        except TimeoutError:
            raise PoolTimeout() from None
        finally:
            self._waiting -= 1
        self._busy += 1
        loop = asyncio.get_running_loop()
        try:
            w.conn.send((operation, payload, budget_s))
            fut = loop.run_in_executor(None, w.conn.poll, max(0.0, deadline - time.monotonic()))
            try:
                ready = await asyncio.shield(fut)
            except asyncio.CancelledError:
                # the client went away: let the worker finish, then put it back (in the background)
                loop.run_in_executor(None, self._drain_and_return, w, fut, deadline, loop)
                w = None  # type: ignore[assignment]
                raise
            if not ready:
                new = await loop.run_in_executor(None, self._replace, w)
                w = new
                raise PoolTimeout()
            try:
                return w.conn.recv()
            except (EOFError, OSError):
                w = await loop.run_in_executor(None, self._replace, w)
                raise WorkerDied() from None
        except (BrokenPipeError, EOFError, OSError):
            w = await loop.run_in_executor(None, self._replace, w)
            raise WorkerDied() from None
        finally:
            self._busy -= 1
            if w is not None:
                if not w.process.is_alive():
                    w = await loop.run_in_executor(None, self._replace, w)
                self._idle.put_nowait(w)

    def _drain_and_return(self, w: _Worker, fut, deadline: float, loop) -> None:
        try:
            ready = fut.result(timeout=max(0.0, deadline - time.monotonic()) + 1)
            if ready:
                w.conn.recv()
            else:
                w = self._replace(w)
        except Exception:
            w = self._replace(w)
        loop.call_soon_threadsafe(self._idle.put_nowait, w)  # type: ignore[union-attr]
