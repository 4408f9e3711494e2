"""The kinematics kernels at the baseline and at x86-64-v3, both loaded in one process and timed
interleaved (minimum and median of 200 calls on 256 configurations; contention only adds time), with
and without their four-lane copy, and whether the two levels give the same bits
(benchmarks/results/isa-dispatch.txt).

``PYTHONPATH=<pkg> FTPLAN_KERNEL_DIRS= python benchmarks/isa_kernels.py`` (on a CPU with x86-64-v3)."""

from __future__ import annotations

import os
import statistics
import time

import numpy as np

import ftplan.solver.native.compiled as compiled
from ftplan.solver import preset
from ftplan.solver.kinematics.model import Kinematics
from ftplan.solver.manifolds.seeding import random_configurations
from ftplan.solver.native.isa import BASELINE, X86_64_V3
from ftplan.solver.native.kernel_cache import cache_dir


def _kernel(fn, vector: bool, level: str):
    os.environ["FTPLAN_ISA"] = level
    if vector or level == BASELINE:
        return compiled.kernel(fn, wait=True, vector=vector)
    # a kernel without four lanes is never loaded at v3 (this measurement is why): built here for the comparison
    path = cache_dir() / f"{fn.name()}-v3-{compiled._key(fn, '', False, X86_64_V3)}.so"
    return compiled._build(fn, path, "", False, X86_64_V3)


def _times(k, args, out: list) -> None:
    t0 = time.perf_counter()
    k.batch(*args)
    out.append(time.perf_counter() - t0)


def main() -> None:
    print(compiled.status())
    for name, task in (("panda", "pose"), ("panda", "position"), ("planar3-100", None)):
        robot = preset(name, task) if task else preset(name)
        kin = Kinematics(robot)
        Q = random_configurations(robot, 256, np.random.default_rng(0))
        xp = kin.target_param(kin.task_vector(Q[:1])[0])
        for f, args in (("newton_ik", (Q, xp)), ("res_jac", (Q, xp)), ("jac", (Q,)), ("residual", (Q, xp))):
            fn = getattr(kin, f)
            for vector in (True, False):
                kb, kv = _kernel(fn, vector, "baseline"), _kernel(fn, vector, "x86-64-v3")
                same = all(a.tobytes() == b.tobytes() for a, b in zip(kb.batch(*args), kv.batch(*args)))
                tb: list[float] = []
                tv: list[float] = []
                for _ in range(200):
                    _times(kb, args, tb)
                    _times(kv, args, tv)
                print(f"{name:12s} {task or '':8s} {f:10s} lanes {kb.lanes} levels {kb.level}/{kv.level}: "
                      f"min {min(tb) * 1e6:8.1f} / {min(tv) * 1e6:8.1f} us ({min(tb) / min(tv):.2f}x), "
                      f"median {statistics.median(tb) * 1e6:8.1f} / {statistics.median(tv) * 1e6:8.1f} us; bits equal {same}", flush=True)


if __name__ == "__main__":
    main()
