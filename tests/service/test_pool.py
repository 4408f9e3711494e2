"""Tests of the solver worker pool (service.pool) driven directly with asyncio, real worker processes.

Time checks are the pool's contract (an answer at the budget), with generous slack for a shared
machine: ``elapsed < budget + 0.5 s``.  ``__sleep__`` is the worker's test operation that sleeps
past any budget; the real slow request is a fine workspace map.
"""
from __future__ import annotations

import asyncio
import json
import os
import signal
import time

import numpy as np
import pytest

from ftplan.service.pool import PoolTimeout, WorkerDied, WorkerPool

FT = json.dumps({"robot": {"preset": "planar3"}, "configurations": [[0.0, np.pi / 2, 0.0]]})
SLOW_MAP = json.dumps({"robot": {"preset": "planar3"}, "x_range": [-2.9, 2.9], "y_range": [-2.9, 2.9], "nx": 60, "ny": 60})


def _check_ft_reply(reply: tuple) -> None:
    """planar3 (links 1, 1, 1) at (0, pi/2, 0): J = [[-2, -2, -1], [1, 0, 0]]; locking joint 0 leaves
    [[-2, -1], [0, 0]] (singular), so k_fm = 0."""
    assert reply[0] == "ok", reply
    resp = json.loads(reply[1])
    assert resp["k_fm"][0] == pytest.approx(0.0, abs=1e-7)


async def _until(predicate, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        await asyncio.sleep(0.05)
    return predicate()


@pytest.mark.slow
def test_idle_worker_killed_is_respawned_without_traffic():
    async def go():
        pool = WorkerPool(2, warm=False)
        await pool.start()
        try:
            assert pool.alive and pool.replaced == 0
            victim = pool._workers[0].process
            os.kill(victim.pid, signal.SIGKILL)
            victim.join(5)
            # no request is sent: the monitor alone brings the pool back
            assert await _until(lambda: pool.alive, 30.0), "pool not alive again 30 s after kill -9 of an idle worker"
            assert await _until(lambda: pool.replaced == 1 and pool.busy == 0 and all(
                w.state == "idle" for w in pool._workers), 30.0), "successor not ready within 30 s"
            assert all(w.process.pid != victim.pid for w in pool._workers)
            for _ in range(3):  # every worker answers (both slots, in turn)
                _check_ft_reply(await pool.run("failure-tolerance", FT, 30))
            assert pool.replaced == 1
        finally:
            await pool.stop()

    asyncio.run(go())


@pytest.mark.slow
def test_request_not_started_on_dead_worker_runs_on_a_live_one():
    async def go():
        # the monitor is off, so the dead worker is still in the idle queue when the request comes
        pool = WorkerPool(1, warm=False, monitor_interval_s=3600)
        await pool.start()
        try:
            w = pool._workers[0]
            os.kill(w.process.pid, signal.SIGKILL)
            w.process.join(5)
            reply = await pool.run("failure-tolerance", FT, 60)
            _check_ft_reply(reply)
            assert pool.replaced == 1 and pool.alive
        finally:
            await pool.stop()

    asyncio.run(go())


@pytest.mark.slow
def test_request_sent_to_a_worker_that_died_before_taking_it_is_retried():
    async def go():
        # the worker looks alive when taken from the queue but is dead: sending (or the missing
        # acknowledgement) shows that the request never started, so it runs on the successor
        pool = WorkerPool(1, warm=False, monitor_interval_s=3600)
        await pool.start()
        try:
            w = pool._workers[0]
            os.kill(w.process.pid, signal.SIGKILL)
            w.process.join(5)
            w.process.is_alive = lambda: True  # a death not yet visible to the pool
            reply = await pool.run("failure-tolerance", FT, 60)
            _check_ft_reply(reply)
            assert pool.replaced == 1
        finally:
            await pool.stop()

    asyncio.run(go())


@pytest.mark.slow
def test_worker_dying_mid_request_is_worker_died():
    async def go():
        pool = WorkerPool(1, warm=False)
        await pool.start()
        try:
            with pytest.raises(WorkerDied):
                await pool.run("__crash__", "", 30)
            _check_ft_reply(await pool.run("failure-tolerance", FT, 30))
            assert pool.replaced == 1
        finally:
            await pool.stop()

    asyncio.run(go())


@pytest.mark.slow
def test_timeout_while_running_is_raised_at_the_budget():
    async def go():
        pool = WorkerPool(1, warm=False)
        await pool.start()
        try:
            t0 = time.monotonic()
            with pytest.raises(PoolTimeout) as info:
                await pool.run("__sleep__", "60", 0.5)
            elapsed = time.monotonic() - t0
            assert 0.5 <= elapsed < 0.5 + 0.5, elapsed
            exc = info.value
            assert exc.phase == "running" and exc.budget_s == 0.5
            assert 0.5 <= exc.elapsed_s <= elapsed
            assert "ran past its time budget of 0.5 s" in str(exc)
            # the overrunning worker is replaced in the background, after the answer
            assert await _until(lambda: pool.alive and pool.replaced == 1, 30.0)
            _check_ft_reply(await pool.run("failure-tolerance", FT, 30))
        finally:
            await pool.stop()

    asyncio.run(go())


@pytest.mark.slow
def test_worker_finishing_within_the_grace_is_not_replaced():
    async def go():
        pool = WorkerPool(1, warm=False, grace_s=5.0)
        await pool.start()
        try:
            pid = pool._workers[0].process.pid
            t0 = time.monotonic()
            with pytest.raises(PoolTimeout) as info:
                await pool.run("__sleep__", "1.5", 0.5)
            assert time.monotonic() - t0 < 0.5 + 0.5
            assert info.value.phase == "running"
            assert pool.busy == 1  # still finishing its request, in the background
            assert await _until(lambda: pool.busy == 0, 10.0)
            assert pool.replaced == 0 and pool._workers[0].process.pid == pid
            _check_ft_reply(await pool.run("failure-tolerance", FT, 30))
        finally:
            await pool.stop()

    asyncio.run(go())


@pytest.mark.slow
def test_real_slow_request_answers_at_the_budget():
    async def go():
        pool = WorkerPool(1, warm=False)
        await pool.start()
        try:
            t0 = time.monotonic()
            # two lines of defence race at the budget, and either may answer first: the pool's own
            # deadline (PoolTimeout), or the worker's time-budget scope of the budget it was sent
            # (a little less than the pool's, less the pipe's latency), which replies with an error
            try:
                reply = await pool.run("workspace-map", SLOW_MAP, 0.3)
            except PoolTimeout as exc:
                assert exc.phase == "running"
            else:
                assert reply[0] == "error" and reply[1] == "time-budget-exceeded", reply
            assert time.monotonic() - t0 < 0.3 + 0.5
        finally:
            await pool.stop()

    asyncio.run(go())


@pytest.mark.slow
def test_queue_time_counts_against_the_budget():
    async def go():
        pool = WorkerPool(1, max_queue=4, warm=False)
        await pool.start()
        try:
            blocker = asyncio.create_task(pool.run("__sleep__", "3", 30))
            assert await _until(lambda: pool.busy == 1, 10.0)
            t0 = time.monotonic()
            with pytest.raises(PoolTimeout) as info:
                await pool.run("failure-tolerance", FT, 1.0)
            elapsed = time.monotonic() - t0
            assert 1.0 <= elapsed < 1.0 + 0.5, elapsed
            exc = info.value
            assert exc.phase == "queued" and exc.budget_s == 1.0
            assert "waited in the queue past its time budget of 1 s" in str(exc)
            assert "queue time counts against the budget" in str(exc)
            # nobody was replaced: the busy worker finishes its own request
            assert (await blocker) == ("ok", "{}")
            assert pool.replaced == 0 and pool.waiting == 0 and pool.busy == 0
        finally:
            await pool.stop()

    asyncio.run(go())


@pytest.mark.slow
def test_caller_going_away_leaves_the_worker_to_finish():
    async def go():
        pool = WorkerPool(1, warm=False)
        await pool.start()
        try:
            task = asyncio.create_task(pool.run("__sleep__", "1", 30))
            assert await _until(lambda: pool.busy == 1, 10.0)
            task.cancel()
            with pytest.raises(asyncio.CancelledError):
                await task
            assert await _until(lambda: pool.busy == 0, 10.0)
            assert pool.replaced == 0
            _check_ft_reply(await pool.run("failure-tolerance", FT, 30))
        finally:
            await pool.stop()

    asyncio.run(go())


@pytest.mark.slow
def test_bad_budget_and_stopped_pool_are_clear_errors():
    async def go():
        pool = WorkerPool(1, warm=False)
        with pytest.raises(RuntimeError, match="not running"):
            await pool.run("failure-tolerance", FT, 1)
        await pool.start()
        try:
            for bad in (0.0, -1.0, float("nan"), float("inf")):
                with pytest.raises(ValueError, match="positive"):
                    await pool.run("failure-tolerance", FT, bad)
        finally:
            await pool.stop()
        assert not pool.alive

    asyncio.run(go())
