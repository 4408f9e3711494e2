"""The solver's one LRU (``ftplan.solver.kinematics.cache.LRU``): bound, eviction order, recency, thread safety."""

from __future__ import annotations

import threading

import pytest

from ftplan.solver.kinematics.cache import LRU


def test_bound_and_least_recently_used_eviction() -> None:
    lru: LRU[int, str] = LRU(3)
    for k in range(3):
        lru.put(k, str(k))
    assert lru.get(0) == "0"  # 0 becomes the most recent: 1 is now the oldest
    lru.put(3, "3")
    assert len(lru) == 3 and lru.peek(1) is None and [k for k, _ in lru.items()] == [2, 0, 3]
    assert lru.peek(2) == "2" and [k for k, _ in lru.items()] == [2, 0, 3]  # peek leaves the order alone
    assert (lru.hits, lru.misses) == (1, 0)
    assert lru.get(99) is None and lru.misses == 1


def test_get_or_build_builds_once_per_key_and_setdefault_under_the_lock() -> None:
    lru: LRU[str, list[int]] = LRU(2)
    calls = []
    for _ in range(3):
        lru.get_or_build("a", lambda: calls.append(1) or [1])
    assert calls == [1]
    made = []

    def worker() -> None:
        lru.setdefault("b", lambda: made.append(1) or [2])

    threads = [threading.Thread(target=worker) for _ in range(16)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert made == [1] and lru.peek("b") == [2]


def test_bound_must_be_positive() -> None:
    with pytest.raises(ValueError):
        LRU(0)
