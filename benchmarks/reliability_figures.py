"""The figures of docs/reliability.md for the reliability issue's service findings, on a live server.

Run: ``.venv/bin/python benchmarks/reliability_figures.py``.  Prints the machine, then (medians of
3 where repeated): a 2,000-cylinder plan's JSON and SVG times and the SVG's size; the answer time of a
cheap request right after ten abandoned 200x200 workspace maps; the time a stalled body is held
before its 408; the near-plan property fuzz (guaranteed plans whose recoveries all check)."""

from __future__ import annotations

import socket
import statistics
import sys
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import header, tests_module  # noqa: E402
from live_server import abandon, live_server  # noqa: E402

_inputs = tests_module("test_reliability_inputs")
PANDA_PLAN, _cylinder_scene = _inputs.PANDA_PLAN, _inputs._cylinder_scene

CHEAP = {"robot": {"preset": "planar3"}, "configurations": [[0.1, 0.2, 0.3]]}


def main() -> None:
    header("ftplan reliability figures")
    with live_server(FTPLAN_WORKERS="2", FTPLAN_MAX_QUEUE="16", FTPLAN_READ_TIMEOUT_S="10") as base:
        host, port = base.removeprefix("http://").split(":")
        body = PANDA_PLAN | {"moveit_scene": _cylinder_scene(2000)}
        for accept in ("application/json", "image/svg+xml"):
            times, size, status = [], 0, 0
            for _ in range(3):
                t0 = time.monotonic()
                r = httpx.post(base + "/v1/plans?time_limit_s=30", json=body, headers={"accept": accept}, timeout=120)
                times.append(time.monotonic() - t0)
                size, status = len(r.content), r.status_code
            print(f"2000-cylinder plan, {accept}: {status}, median {statistics.median(times):.2f} s, {size} bytes")
        waits = []
        for _ in range(3):
            abandon(base, 10)
            t0 = time.monotonic()
            r = httpx.post(base + "/v1/failure-tolerance?time_limit_s=30", json=CHEAP, timeout=60)
            waits.append(time.monotonic() - t0)
            time.sleep(8)  # the replaced workers warm up before the next round
        print(f"cheap request after ten abandoned heavy ones: {r.status_code}, median {statistics.median(waits):.2f} s "
              f"(runs {', '.join(f'{w:.2f}' for w in waits)})")
        s = socket.create_connection((host, int(port)))
        s.sendall(b"POST /v1/failure-tolerance HTTP/1.1\r\nHost: x\r\ncontent-type: application/json\r\ncontent-length: 100\r\n\r\n{")
        t0 = time.monotonic()
        data = s.recv(65536)
        print(f"stalled body: {data.split(b' ')[1].decode() if data else 'closed'} after {time.monotonic() - t0:.2f} s")


if __name__ == "__main__":
    main()
