"""A flood of distinct robots (each a new kinematics to compile) against a preset request's latency.

Run: ``.venv/bin/python benchmarks/bench_kernel_flood.py``.  A live server (2 workers, an empty
kernel cache in a temporary directory): the median of a planar3-100 plan request alone, then while
20 requests for distinct 12-link DH robots (1 s budgets) arrive; and the kernel cache's size after
them against ``FTPLAN_KERNEL_CACHE_MB`` (8).  Compilations run off the request path, one per host at
a time, and die with their worker when it is stopped at its budget."""

from __future__ import annotations

import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import header  # noqa: E402
from live_server import live_server  # noqa: E402

PRESET = {"robot": {"preset": "planar3-100"}, "start": [150, 0], "goal": [100, 120],
          "obstacles": [{"type": "circle", "center": [-150, 50], "radius": 20}]}


def dh_robot(i: int) -> dict:
    links = [{"a": 0.1 + 0.01 * ((i + k) % 7), "alpha": 1.5707963 * (k % 2), "d": 0.05 * (k % 3), "offset": 0.0} for k in range(12)]
    return {"type": "dh", "convention": "standard", "links": links, "task": "position"}


def median_ms(base: str, n: int = 15) -> float:
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        r = httpx.post(base + "/v1/plans?time_limit_s=30", json=PRESET, timeout=60)
        ts.append((time.perf_counter() - t0) * 1e3)
        assert r.status_code == 200, r.text
    return statistics.median(ts)


def main() -> None:
    header("ftplan kernel flood")
    with tempfile.TemporaryDirectory() as cache, live_server(FTPLAN_WORKERS="2", FTPLAN_MAX_QUEUE="64", FTPLAN_CACHE_DIR=cache,
                                                             FTPLAN_KERNEL_CACHE_MB="8", FTPLAN_WARM_WORKERS="true") as base:
        alone = median_ms(base)

        def flood() -> None:
            for i in range(20):
                body = {"robot": dh_robot(i), "configurations": [[0.1] * 12]}
                httpx.post(base + "/v1/failure-tolerance?time_limit_s=1", json=body, timeout=30)

        t = threading.Thread(target=flood)
        t.start()
        during = median_ms(base)
        t.join()
        size = sum(f.stat().st_size for f in (Path(cache) / "kernels").glob("*.so")) / 1e6 if (Path(cache) / "kernels").exists() else 0.0
        print(f"planar3-100 plan median alone {alone:.1f} ms, during the flood {during:.1f} ms (ratio {during / alone:.2f})")
        print(f"kernel cache after the flood: {size:.2f} MB (limit 8 MB)")


if __name__ == "__main__":
    main()
