"""The kernel cache's size bound while 50 distinct robots are planned.

Run: ``.venv/bin/python benchmarks/kernel_cache_bound.py [--robots 50] [--cache-mb 2]``.  An empty
kernel cache in a temporary directory, ``FTPLAN_KERNEL_CACHE_MB`` set small; 50 planar 3R and 4R
robots with distinct link lengths, each planned (its kinematics compiled on first use, in the
background, while the pure path answers), then planned again once its kernels are built.  After
every robot: the cache's bytes on disk (must stay at most the setting), its artefacts (each must
pass its SHA-256 record), and the plan's status on both passes (must be equal).  At the end the
first robot, whose kernels were evicted long ago, is planned again and compared with its first
answer (a rebuilt kernel gives the same status and the path within 1e-9 rad)."""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import header  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=50)
    ap.add_argument("--cache-mb", type=float, default=2.0)
    args = ap.parse_args()
    os.environ["FTPLAN_CACHE_DIR"] = tempfile.mkdtemp(prefix="ftplan-cache-bound-")
    os.environ["FTPLAN_KERNEL_DIRS"] = ""  # nothing prebuilt: every robot compiles into the cache
    os.environ["FTPLAN_KERNEL_CACHE_MB"] = str(args.cache_mb)
    import numpy as np

    from ftplan.solver import plan, planar_robot
    from ftplan.solver.native import compiled
    from ftplan.solver.native.kernel_cache import cache_dir, verified

    header(f"kernel cache bound: {args.robots} distinct robots, FTPLAN_KERNEL_CACHE_MB={args.cache_mb}")
    print(f"kernels: {compiled.status()}")
    limit = args.cache_mb * 1e6
    cache = cache_dir()
    worst, compiles, bad = 0, [], []
    first = None
    for i in range(args.robots):
        n = 3 + i % 2
        links = [1.0 + 0.01 * i, 0.8 + 0.003 * i, 0.6] + ([0.4] if n == 4 else [])
        robot = planar_robot(links)
        reach = sum(links)
        start, goal = [0.55 * reach, 0.2 * reach], [-0.2 * reach, 0.6 * reach]
        a = plan(robot, start, goal, None)
        t0 = time.perf_counter()
        while compiled.pending():
            time.sleep(0.02)
        compiles.append(time.perf_counter() - t0)
        b = plan(robot, start, goal, None)  # on the compiled kernels
        if first is None:
            first = (links, start, goal, b)
        files = list(cache.glob("*.so"))
        size = sum(f.stat().st_size for f in files)
        worst = max(worst, size)
        if size > limit or not all(verified(f, remove=False) for f in files) or a.status != b.status:
            bad.append((i, size, a.status, b.status))
        print(f"robot {i:2d} ({n}R): {a.status:>26} / {b.status:<26} cache {size / 1e6:5.2f} MB in {len(files):3d} artefacts")
    links, start, goal, ref = first
    again = plan(planar_robot(links), start, goal, None)
    while compiled.pending():
        time.sleep(0.02)
    again = plan(planar_robot(links), start, goal, None)
    same = again.status == ref.status and (ref.path is None or np.allclose(again.path, ref.path, atol=1e-9, rtol=0))
    print(f"largest cache size: {worst / 1e6:.2f} MB of {args.cache_mb} MB; compile wait per robot: median {statistics.median(compiles):.2f} s")
    print(f"first robot after eviction and rebuild: status {again.status}, same plan: {same}")
    print(f"violations: {len(bad)} {bad[:5]}")
    return 0 if not bad and same else 1


if __name__ == "__main__":
    raise SystemExit(main())
