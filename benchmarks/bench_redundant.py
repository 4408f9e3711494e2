"""Planner benchmark for r >= 2: the planar 4R arm (links 75 x 4, continuous joints, r = 2) on 002
scenarios ("A Computational Feasibility Study of Failure-Tolerant Path Planning", Sec. IV) at 0
and 20 obstacles, and the Panda (URDF, collision capsules) from the start configuration of
generated table cells for the position task (r = 4) and the axis task (r = 2), and the guaranteed
modified-DH Panda plans of the tests (one ball; five repeats of one request).  Median and p90
of the total and of each step, in one process (one core), after one warm-up plan per robot; the
steps are wall times, ``cpu`` the process time of the whole plan (steadier on a shared machine).

    .venv/bin/python benchmarks/bench_redundant.py [--per-count 30] [--cells 6] [--profile DIR]

``--profile DIR`` also writes cProfile's 25 costliest functions by cumulative time per case to
``DIR/<case>.txt``.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import statistics
import sys
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import header  # noqa: E402

from ftplan.solver import planar_robot, urdf_robot  # noqa: E402
from ftplan.solver.geometry.arm import Obstacles  # noqa: E402
from ftplan.solver.geometry.work_cells import generate_cell  # noqa: E402
from ftplan.solver.planning import Plan, PlanOptions, plan  # noqa: E402
from ftplan.solver.robots.presets import DATA_DIR  # noqa: E402
from ftplan.study.scenarios import scenario  # noqa: E402

STEPS = ("manifolds", "obstacle_free", "necessary", "sufficient", "total")
OPTS = PlanOptions(method="surface", time_limit_s=120)


def panda(task: str):
    text = (DATA_DIR / "panda/panda_collision.urdf").read_text()
    srdf = (DATA_DIR / "panda/panda.srdf").read_text()
    return urdf_robot(text, "panda_link0", "panda_link8", task=task, srdf=srdf, mesh_dir=str(DATA_DIR / "panda"))


def four_r_cases(count: int, n: int) -> list[Callable[[], Plan]]:
    robot = planar_robot([75.0] * 4, joint_limits=None, name="planar4-75")
    scs = [scenario(0, count, i) for i in range(n)]
    return [partial(plan, robot, sc.start, sc.goal, sc.obstacles, OPTS) for sc in scs]


def panda_cases(task: str, n: int) -> list[Callable[[], Plan]]:
    robot = panda(task)
    cells = [generate_cell(robot, "table", seed=seed, goals=1) for seed in range(n)]
    return [partial(plan, robot, None, c.goals[0], c.scene, OPTS, start_configuration=c.start_configuration) for c in cells]


def panda_sphere_cases(task: str) -> list[Callable[[], Plan]]:
    """The guaranteed Panda plans of tests/solver/planning/test_planning_redundant.py (modified-DH Panda, one ball
    of radius 0.1 m): from Q0 to the task point of q1."""
    from ftplan.solver import dh_robot, preset
    from ftplan.solver.kinematics.model import kinematics

    p = preset("panda-dh")
    robot = dh_robot(p.links, convention=p.convention, tool=p.tool, joint_limits=list(zip(p.lower, p.upper)), task=task)
    q0 = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
    q1 = np.array([0.8, 0.1, 0.0, -1.6, 0.0, 1.8, 0.8]) if task == "position" else np.array([0.3, -0.2, 0.0, -2.0, 0.0, 1.9, 0.8])
    goal = kinematics(robot).task_vector(q1[None])[0]
    ball = Obstacles(np.array([[0.3, -0.5, 0.3]]), np.array([0.1]))
    return [partial(plan, robot, None, goal, ball, OPTS, start_configuration=q0)] * 5


def run(name: str, cases: list[Callable[[], Plan]], profile: Path | None) -> None:
    cases[0]()  # warm-up: CasADi functions and IPOPT solvers built once per robot
    prof = cProfile.Profile(time.process_time) if profile else None  # CPU time: steadier on a shared machine
    times: dict[str, list[float]] = {s: [] for s in STEPS}
    cpu: list[float] = []
    status = []
    for c in cases:
        if prof:
            prof.enable()
        t0 = time.process_time()
        p = c()
        cpu.append((time.process_time() - t0) * 1e3)
        if prof:
            prof.disable()
        status.append(p.status)
        for s in STEPS:
            times[s].append(p.timings_ms.get(s, 0.0))
    g = status.count("guaranteed")
    cells = "  ".join(f"{s} {statistics.median(times[s]):7.1f}/{np.percentile(times[s], 90):7.1f}" for s in STEPS)
    print(f"{name:<22} n={len(cases):3d} guaranteed {g:3d}  median/p90 [ms]: {cells}  "
          f"cpu {statistics.median(cpu):7.1f}/{np.percentile(cpu, 90):7.1f}")
    if prof and profile:
        buf = io.StringIO()
        pstats.Stats(prof, stream=buf).sort_stats("cumulative").print_stats(25)
        profile.mkdir(parents=True, exist_ok=True)
        (profile / f"{name.replace(' ', '_')}.txt").write_text(buf.getvalue())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--per-count", type=int, default=30, help="4R scenarios per obstacle count")
    ap.add_argument("--cells", type=int, default=6, help="Panda table cells (seeds) per task")
    ap.add_argument("--only", default="4R-0,4R-20,panda-position,panda-axis,panda-position-ball,panda-axis-ball")
    ap.add_argument("--profile", type=Path, default=None)
    a = ap.parse_args()
    header("ftplan planner, r >= 2 (planar 4R on 002 scenarios; Panda in table cells from the start configuration)")
    make = {
        "4R-0": lambda: four_r_cases(0, a.per_count),
        "4R-20": lambda: four_r_cases(20, a.per_count),
        "panda-position": lambda: panda_cases("position", a.cells),
        "panda-axis": lambda: panda_cases("axis", a.cells),
        "panda-position-ball": lambda: panda_sphere_cases("position"),
        "panda-axis-ball": lambda: panda_sphere_cases("axis"),
    }
    for name in a.only.split(","):
        run(name, make[name](), a.profile)


if __name__ == "__main__":
    main()
