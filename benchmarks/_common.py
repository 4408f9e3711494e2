"""Shared helpers for the benchmarks: machine description and robust timing (medians)."""

from __future__ import annotations

import json
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

TESTS = Path(__file__).resolve().parents[1] / "tests"


def tests_module(name: str):
    """The test module ``name`` (a file ``name.py`` somewhere under ``tests/``, which mirrors the
    packages), imported with ``tests/`` and its own folder on ``sys.path`` as pytest has them, for
    a benchmark that reuses a test's scenarios or its independent checks."""
    import importlib

    found = sorted(TESTS.rglob(f"{name}.py"))
    if len(found) != 1:
        raise ImportError(f"{len(found)} test modules named {name!r} under {TESTS}")
    for folder in (str(TESTS), str(found[0].parent)):
        if folder not in sys.path:
            sys.path.insert(0, folder)
    return importlib.import_module(name)


def machine() -> str:
    """CPU model, cores, Python and OS (the same description the study report gives)."""
    from ftplan.study.report import machine as _machine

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


def run_lines(load_start: tuple[float, float, float], wall_s: float, workers: int) -> list[str]:
    """The command, machine, load and wall-time lines (markdown, hard line breaks) that open the
    report of a study-like benchmark run in a pool of ``workers`` processes."""
    return [
        f"command: `{' '.join(['python'] + sys.argv)}`  ",
        f"machine: {machine()}; load average at start {load_start[0]:.1f}, at end {os.getloadavg()[0]:.1f}  ",
        f"date: {time.strftime('%Y-%m-%d %H:%M:%S %Z')}; wall {wall_s:.0f} s on {workers} worker processes "
        "(a shared machine inflates wall times: compare medians and ratios, not single times)",
    ]


def write_results(out: str | Path, report_name: str, text: str, rows: list[dict]) -> Path:
    """Write ``text`` to ``out/report_name`` and ``rows`` to ``out/rows.json`` (the folder made if
    needed); returns the folder."""
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / report_name).write_text(text)
    (folder / "rows.json").write_text(json.dumps(rows, indent=1))
    return folder
