"""Shared helpers for the benchmarks: machine description and robust timing (medians)."""

from __future__ import annotations

import os
import statistics
import sys
import time
from collections.abc import Callable


def machine() -> str:
    """CPU model, cores, Python and OS (the same description the study report gives)."""
    from ftplan.service.report import machine as _machine

    return _machine()


def header(title: str) -> None:
    print(f"# {title}")
    print(f"command: {' '.join([os.path.basename(sys.executable)] + sys.argv)}")
    print(f"machine: {machine()}")
    print(f"date:    {time.strftime('%Y-%m-%d %H:%M:%S %Z')}")


def timed(fn: Callable[[], object], repeat: int) -> list[float]:
    """Wall times in ms of ``repeat`` calls (after one warm-up call)."""
    fn()
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t0) * 1e3)
    return out


def summary(name: str, times_ms: list[float], unit: str = "ms") -> None:
    q = statistics.quantiles(times_ms, n=10) if len(times_ms) >= 10 else [min(times_ms)] * 9
    print(
        f"{name:<48} median {statistics.median(times_ms):9.3f} {unit}   p10 {q[0]:9.3f}   p90 {q[-1]:9.3f}   n={len(times_ms)}"
    )
