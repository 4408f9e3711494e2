"""``ftplan kernels --out DIR``: compile the presets' kinematics kernels and the robot-independent
native loops into DIR, for hosts without a C compiler (the container image builds them in its
build stage; point ``FTPLAN_KERNEL_DIRS`` at DIR where they run).

The kernels are made by running the service's own work on every preset (the warm-up, then plans
with obstacles by each method, a cell plan for the spatial arms, the measures, the joint
constraints' certificate residual of every preset task), so that what is
compiled is what requests use; every artefact is copied with its SHA-256 record
(:func:`ftplan.solver.native.kernel_cache.verified`).

Both instruction-set levels (:func:`ftplan.solver.native.isa.isa`): the work runs on baseline
kernels (the building CPU need not have AVX2), then every kernel it asked for is compiled again at
x86-64-v3 where that level applies (the four-lane kernels; on x86-64, with a compiler that knows
the level), without being loaded.  A host loads the v3 artefact when its CPU has the level, else
the baseline one."""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import cast

import numpy as np


def _exercise() -> None:
    """The presets' work: warm-up kernels, plans among obstacles by each method, a generated cell's
    plan for each spatial arm, the measures."""
    import ftplan.solver.geometry.work_cells as cells
    from ftplan import solver
    from ftplan.service.worker import warm_up
    from ftplan.solver.native import compiled
    from ftplan.solver.robots.base import Task

    warm_up()
    for name in solver.PRESETS:
        robot = solver.preset(name)
        kin = solver.kinematics(robot)
        kin.warm()
        q = np.zeros((4, robot.n)) + np.linspace(0.1, 0.4, 4)[:, None]
        solver.failure_tolerance(robot, q)
        if robot.dim == 2:
            scale = robot.reach / 3
            obstacles = solver.Obstacles(np.array([[-1.5, 0.5]]) * scale, np.array([0.2]) * scale)
            for method in ("surface", "complete", "auto"):
                solver.plan(robot, np.array([1.5, 0.0]) * scale, np.array([1.0, 1.2]) * scale, obstacles,
                            solver.PlanOptions(method=method, time_limit_s=60))
        else:
            cell = cells.generate_cell(robot, "table", seed=0, goals=2)
            for goal in cell.goals[:2]:
                solver.plan(robot, None, goal, cell.scene, solver.PlanOptions(time_limit_s=60),
                            start_configuration=cell.start_configuration)
    from ftplan.solver.manifolds.certificate import certificate
    from ftplan.solver.robots.presets import PRESET_TASKS

    for name in solver.PRESETS:  # the joint constraints' certificate residual, for every task of every preset
        for task in PRESET_TASKS[name]:
            compiled.kernel(certificate(solver.preset(name, cast(Task, task))).fn, wait=True, vector=True)
    if compiled._POOL is not None:  # kernels compiled in the background: wait for them
        compiled._POOL.shutdown(wait=True)


def build(out: Path) -> int:
    """Compile into ``out`` (created); returns the number of artefacts written."""
    from ftplan.solver.native import compiled
    from ftplan.solver.native.isa import BASELINE, ISA_LEVELS, compiler
    from ftplan.solver.native.kernel_cache import verified

    if compiler() is None:
        print("ftplan kernels: no C compiler found ($CC or cc): nothing can be built here", file=sys.stderr)
        return 0
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["FTPLAN_CACHE_DIR"] = tmp
        os.environ["FTPLAN_KERNEL_DIRS"] = ""  # build everything here, load nothing prebuilt
        os.environ.pop("FTPLAN_NO_CODEGEN", None)
        os.environ["FTPLAN_ISA"] = BASELINE  # the work runs on baseline kernels, on any CPU
        _exercise()
        wide = {level: compiled.build_at(level) for level in ISA_LEVELS[1:]}
        count = 0
        for so in sorted((Path(tmp) / "kernels").glob("*.so")):
            if verified(so, remove=False):
                shutil.copy2(so, out / so.name)
                shutil.copy2(so.with_name(so.name + ".sha256"), out / (so.name + ".sha256"))
                count += 1
    levels = "".join(f", {n} of them {level}" for level, n in wide.items() if n)
    print(f"ftplan kernels: {count} kernels in {out}{levels} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    return count
