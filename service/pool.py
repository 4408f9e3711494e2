"""A pool of solver worker processes with per-request time budgets.

Solver work runs in separate processes (IPOPT solves in parallel threads are known to crash in
CasADi; processes also let a runaway request be stopped).  Each worker handles one request at a
time.  A request waits for an idle worker (at most ``max_queue`` requests wait; beyond that the pool
is *saturated* and the caller answers 503), then runs until its deadline.

Time budget: the deadline of a request is ``t0 + budget_s`` with ``t0`` the moment :meth:`WorkerPool.run`
is called, so time spent waiting in the queue counts against the budget.  The worker is told the
budget that remains when it receives the request (the solver stops itself at it where it can); the
pool answers :class:`PoolTimeout` at the deadline.  After that answer, in the background, the worker
gets ``grace_s`` more seconds to finish (then it simply returns to the pool); a worker still
running then is killed and replaced.

Healing: a monitor task started by :meth:`WorkerPool.start` checks every ``monitor_interval_s``
whether an idle worker died (killed by the OOM killer, ``kill -9``, ...) and replaces it, so
:attr:`WorkerPool.alive` becomes true again without any traffic.  A worker acknowledges each
request before it starts on it; a request whose worker was dead before that acknowledgement never
ran and is handed to another worker.  :class:`WorkerDied` means the request was running when its
worker died.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import math
import multiprocessing as mp
import os
import signal
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess
from typing import Any, Literal

#: the acknowledgement a worker sends when it takes a request, before it starts on it
STARTED = ("started",)


class PoolSaturated(Exception):
    """Every worker is busy and the waiting queue is full."""


class PoolTimeout(Exception):
    """The request's time budget ran out.

    ``phase`` is ``"queued"`` when it never started on a worker (it waited for an idle worker
    past the budget: queue time counts against the budget) and ``"running"`` when it ran past the
    budget on a worker (that worker is given ``WorkerPool.grace_s`` more seconds in the background,
    then killed and replaced).  ``budget_s`` is
    the budget in seconds, ``elapsed_s`` the seconds from the call of :meth:`WorkerPool.run` to
    this exception."""

    def __init__(self, phase: Literal["queued", "running"], budget_s: float, elapsed_s: float) -> None:
        self.phase: Literal["queued", "running"] = phase
        self.budget_s = budget_s
        self.elapsed_s = elapsed_s
        if phase == "running":
            message = f"the request ran past its time budget of {budget_s:g} s"
        else:
            message = (f"the request waited in the queue past its time budget of {budget_s:g} s; "
                       "queue time counts against the budget")
        self.message = message
        super().__init__(message)


class WorkerDied(Exception):
    """The worker process died while running the request; it is being replaced."""


def _worker_main(conn: Connection, warm: bool, env: dict[str, str] | None = None) -> None:  # pragma: no cover - a child process
    os.environ.update(env or {})  # the server's settings the solver side reads (the robot store's directory)
    # a process group of its own: retiring the worker kills the group, so a compiler it started
    # (kernels compiled in the background, ftplan.solver.native.compiled) dies with it
    with contextlib.suppress(OSError, AttributeError):
        os.setpgid(0, 0)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from ftplan.service import worker

    worker.serve(conn, warm)


def _kill_group(process: BaseProcess) -> None:
    """SIGKILL a worker and its process group (its compiler children, :func:`_worker_main`)."""
    pid = process.pid
    if pid is not None and hasattr(os, "killpg"):
        with contextlib.suppress(OSError):
            if os.getpgid(pid) == pid:
                os.killpg(pid, signal.SIGKILL)
    with contextlib.suppress(Exception):
        process.kill()


State = Literal["starting", "idle", "busy", "gone"]


@dataclass(eq=False)
class _Worker:
    process: Any
    conn: Connection
    state: State = "starting"
    started: bool = False  # the current request was acknowledged (written by the exchange thread)
    successor: bool = False  # the first successor of a retired worker (not one after a failed start)


# outcomes of one exchange with a worker (computed in a thread, acted upon on the event loop)
Outcome = tuple[Literal["reply", "not-started", "died", "timeout"], Any]


class WorkerPool:
    """``size`` worker processes, ``max_queue`` waiting requests; ``env``: settings the workers read
    from their environment (every worker gets the same plan-token key, :mod:`.plan_token`).

    Budget: :meth:`run` answers within ``budget_s`` seconds of its call, and queue time counts
    against the budget: a request that waits for an idle worker has that much less time to run, and
    one still waiting at its deadline gets ``PoolTimeout(phase="queued")`` without touching any
    worker.  A request still running at its deadline gets ``PoolTimeout(phase="running")``; its
    worker may finish within ``grace_s`` more seconds (then it serves again), otherwise it is killed
    and replaced in the background.  ``replaced`` counts these replacements and those of dead
    workers, nothing else.

    Every state change happens on the event loop of :meth:`start`; threads only block on pipes."""

    def __init__(self, size: int = 2, max_queue: int = 8, grace_s: float = 1.0, warm: bool = True,
                 monitor_interval_s: float = 0.2, env: dict[str, str] | None = None) -> None:
        self.size = max(1, size)
        from ftplan.service.plan_token import KEY_ENV, process_key_text

        self.env = dict(env or {})
        # one plan-token key for every worker of the pool (the server's setting, else this process's random key)
        self.env.setdefault(KEY_ENV, os.environ.get(KEY_ENV, "").strip() or process_key_text())
        self.max_queue = max(0, max_queue)
        self.grace_s = max(0.0, grace_s)
        self.warm = warm
        self.monitor_interval_s = monitor_interval_s
        self._ctx = mp.get_context("spawn")
        self._idle: asyncio.Queue[_Worker] | None = None
        self._workers: list[_Worker] = []
        self._waiting = 0
        self._threads: ThreadPoolExecutor | None = None
        self._tasks: set[asyncio.Task] = set()
        self._monitor: asyncio.Task | None = None
        self._stopping = False
        #: workers replaced after a timeout or a death (each counted once its successor is ready)
        self.replaced = 0

    # ------------------------------------------------------------------ lifecycle
    def _spawn(self) -> _Worker:
        parent, child = self._ctx.Pipe()
        proc = self._ctx.Process(target=_worker_main, args=(child, self.warm, self.env), daemon=True)
        proc.start()
        child.close()
        return _Worker(proc, parent)

    async def start(self) -> None:
        """Spawn the workers, wait until each is ready (CasADi functions built), start the monitor."""
        self._stopping = False
        self._idle = asyncio.Queue()
        # one thread per worker for requests, one per worker for replacements
        self._threads = ThreadPoolExecutor(max_workers=2 * self.size, thread_name_prefix="ftplan-pool")
        loop = asyncio.get_running_loop()
        self._workers = [self._spawn() for _ in range(self.size)]
        for w in self._workers:
            if await loop.run_in_executor(self._threads, self._await_ready, w):
                w.state = "idle"
                self._idle.put_nowait(w)
            else:
                self._retire(w)
        self._monitor = loop.create_task(self._watch())

    @staticmethod
    def _await_ready(w: _Worker, timeout: float = 120.0) -> bool:
        try:
            return bool(w.conn.poll(timeout)) and w.conn.recv() == ("ready",)
        except (EOFError, OSError):
            return False

    async def stop(self) -> None:
        """Stop the monitor and the replacements, ask every worker to exit, kill those that do not."""
        self._stopping = True
        tasks = [t for t in (self._monitor, *self._tasks) if t is not None]
        for t in tasks:
            t.cancel()
        for w in self._workers:
            if w.state == "idle":
                with contextlib.suppress(Exception):
                    w.conn.send(None)
        loop = asyncio.get_running_loop()
        for w in self._workers:
            await loop.run_in_executor(None, w.process.join, 2)
            if w.process.is_alive():
                _kill_group(w.process)
                await loop.run_in_executor(None, w.process.join, 5)
        await asyncio.gather(*tasks, return_exceptions=True)
        if self._threads is not None:
            self._threads.shutdown(wait=False, cancel_futures=True)
        self._workers.clear()
        self._tasks.clear()
        self._monitor = None
        self._idle = None

    # ------------------------------------------------------------------ state
    @property
    def alive(self) -> bool:
        """The pool serves requests: it is running and every slot holds a live, ready worker or the
        first successor of a retired worker, getting ready (a request then waits for it).  False
        before :meth:`start` finished, after :meth:`stop`, while a dead worker is not yet noticed
        (at most ``monitor_interval_s``) and while a slot's successor failed to start."""
        if self._idle is None or self._stopping or not self._workers:
            return False
        return all(
            (w.state in ("idle", "busy") or (w.state == "starting" and w.successor)) and w.process.is_alive()
            for w in self._workers
        )

    @property
    def busy(self) -> int:
        """Workers handling a request (including one whose caller went away)."""
        return sum(w.state == "busy" for w in self._workers)

    @property
    def waiting(self) -> int:
        return self._waiting

    # ------------------------------------------------------------------ healing
    async def _watch(self) -> None:
        """The monitor: replace idle workers that died (busy ones are handled by their request)."""
        while not self._stopping:
            for w in list(self._workers):
                if w.state == "idle" and not w.process.is_alive():
                    self._retire(w)
            await asyncio.sleep(self.monitor_interval_s)

    def _retire(self, w: _Worker) -> None:
        """Kill ``w`` (if still running) and put a successor in its slot at once; it gets ready in
        the background."""
        if w.state == "gone":
            return
        w.state = "gone"
        _kill_group(w.process)
        if self._stopping:
            return
        new = self._spawn()
        new.successor = True
        self._workers = [new if x is w else x for x in self._workers]
        task = asyncio.get_running_loop().create_task(self._replace(w, new))
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    async def _replace(self, old: _Worker, new: _Worker) -> None:
        """Reap ``old``, wait until its successor ``new`` is ready; while successors fail to start,
        spawn another after a growing pause (0.5 s, doubling up to 30 s)."""
        loop = asyncio.get_running_loop()
        await loop.run_in_executor(self._threads, old.process.join, 5)
        with contextlib.suppress(Exception):
            old.conn.close()
        # the build directory of a compilation the old worker was running (its compiler died with it)
        from ftplan.solver.native.kernel_cache import remove_orphan_builds

        with contextlib.suppress(OSError):
            await loop.run_in_executor(self._threads, remove_orphan_builds)
        pause = 0.5
        while True:
            ready = await loop.run_in_executor(self._threads, self._await_ready, new)
            if self._stopping or self._idle is None:
                return
            if ready:
                new.state = "idle"
                self.replaced += 1
                self._idle.put_nowait(new)
                return
            new.state = "gone"
            _kill_group(new.process)
            await loop.run_in_executor(self._threads, new.process.join, 5)
            await asyncio.sleep(pause)
            pause = min(2 * pause, 30.0)
            if self._stopping:
                return
            failed, new = new, self._spawn()
            self._workers = [new if x is failed else x for x in self._workers]

    # ------------------------------------------------------------------ requests
    def _idle_count(self) -> int:
        return sum(w.state == "idle" for w in self._workers)

    async def _take(self, deadline: float) -> _Worker | None:
        """The next live idle worker, or None at the deadline."""
        idle = self._idle
        if idle is None:
            raise RuntimeError("the worker pool is not running")
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            self._waiting += 1
            try:
                w = await asyncio.wait_for(idle.get(), timeout=remaining)
            except TimeoutError:
                return None
            finally:
                self._waiting -= 1
            if w.state != "idle":  # retired by the monitor while it sat in the queue
                continue
            if not w.process.is_alive():
                self._retire(w)
                continue
            w.state = "busy"
            return w

    def _exchange(self, w: _Worker, message: tuple, deadline: float) -> Outcome:
        """Send one request and wait for its reply until ``deadline + grace_s`` (in a thread)."""
        w.started = False
        try:
            w.conn.send(message)
            while True:
                if not w.conn.poll(max(0.0, deadline + self.grace_s - time.monotonic())):
                    return ("timeout", w.started)
                reply = w.conn.recv()
                if reply == STARTED:
                    w.started = True
                    continue
                return ("reply", reply)
        except (EOFError, OSError):
            return ("died", True) if w.started else ("not-started", None)

    def _settle(self, w: _Worker, outcome: Outcome) -> None:
        """Return ``w`` to the idle queue after a reply, otherwise retire it."""
        if outcome[0] == "reply" and w.state == "busy" and w.process.is_alive() and self._idle is not None:
            w.state = "idle"
            self._idle.put_nowait(w)
        else:
            self._retire(w)

    def _settle_later(self, w: _Worker, fut: asyncio.Future) -> None:
        if fut.cancelled() or fut.exception() is not None:
            self._retire(w)
        else:
            self._settle(w, fut.result())

    async def run(self, operation: str, payload: object, budget_s: float) -> tuple:
        """Run one operation in a worker within ``budget_s`` seconds from now (queue time included);
        returns the worker's reply tuple.  ``payload``: the validated request model, or its JSON
        (validated by the worker), :func:`ftplan.service.worker.request_of`.

        Raises PoolSaturated (nobody idle and ``max_queue`` requests already waiting), PoolTimeout
        (at the deadline), WorkerDied (the worker died while running the request), ValueError for
        a budget that is not a positive number, RuntimeError when the pool is not running."""
        t0 = time.monotonic()
        if not (math.isfinite(budget_s) and budget_s > 0):
            raise ValueError(f"the time budget must be a positive number of seconds, got {budget_s!r}")
        if self._idle is None or self._threads is None or self._stopping:
            raise RuntimeError("the worker pool is not running")
        if self._idle_count() == 0 and self._waiting >= self.max_queue:
            raise PoolSaturated()
        deadline = t0 + budget_s
        loop = asyncio.get_running_loop()
        while True:
            w = await self._take(deadline)
            if w is None:
                raise PoolTimeout("queued", budget_s, time.monotonic() - t0)
            message = (operation, payload, max(0.0, deadline - time.monotonic()))
            fut = loop.run_in_executor(self._threads, self._exchange, w, message, deadline)
            try:
                outcome = await asyncio.wait_for(asyncio.shield(fut), timeout=max(0.0, deadline - time.monotonic()))
            except TimeoutError:
                # answer now; the worker gets grace_s more, then is settled in the background
                fut.add_done_callback(functools.partial(self._settle_later, w))
                raise PoolTimeout("running" if w.started else "queued", budget_s, time.monotonic() - t0) from None
            except asyncio.CancelledError:
                # the caller went away (its client disconnected): nobody waits for this work, so the
                # worker is stopped now and replaced, rather than left busy until its deadline
                self._retire(w)
                raise
            self._settle(w, outcome)
            kind, detail = outcome
            if kind == "reply":
                return detail
            if kind == "died":
                raise WorkerDied()
            if kind == "timeout":
                raise PoolTimeout("running" if detail else "queued", budget_s, time.monotonic() - t0)
            # "not-started": the worker was dead before it took the request; try another one
