"""Medians of the 002 protocol's plans and of Panda pose and position plans, for a before/after
comparison of two checkouts on one machine in one run.

Run from the checkout to measure, with the code under test first on ``PYTHONPATH`` (a folder whose
``ftplan/solver`` and ``ftplan/service`` link to that checkout's ``solver/`` and ``service/``):
``PYTHONPATH=/tmp/oldpkg .venv/bin/python benchmarks/speed_before_after.py`` and then without
``PYTHONPATH``, alternating (``benchmarks/results/speed-before-after.txt`` was made so).  Each line:
002 plans (40 planar3-100 scenarios of seed 7), Panda plans from a table cell's start state to its
4 goals for the pose task and for the position task; medians of 3 rounds after a warm-up."""

from __future__ import annotations

import statistics
import time

import numpy as np
from ftplan import solver
from ftplan.solver import cells, compiled
from ftplan.solver.study import draw_scenario


def _median_ms(calls, repeat: int = 3) -> float:
    for c in calls:
        c()
    ts = []
    for _ in range(repeat):
        for c in calls:
            t0 = time.perf_counter()
            c()
            ts.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(ts)


def _panda(task: str):
    try:
        return solver.preset("panda", task)
    except TypeError:  # older checkouts: presets take no task; the same URDF and SRDF
        from ftplan.solver.robots.presets import DATA_DIR, _read

        return solver.urdf_robot(_read("panda/panda_collision.urdf"), "panda_link0", "panda_link8", task=task,
                                 srdf=_read("panda/panda.srdf"), name="panda", mesh_dir=str(DATA_DIR / "panda"))


def main() -> None:
    robot = solver.preset("planar3-100")
    rng = np.random.default_rng(7)
    planar = []
    for i in range(40):
        xs, g, c, r = draw_scenario(rng, i % 11)
        obs = solver.Obstacles(c.reshape(-1, 2), r)
        planar.append(lambda xs=xs, g=g, obs=obs: solver.plan(robot, xs, g, obs))
    out = [f"002 {_median_ms(planar):.1f} ms"]
    for task in ("pose", "position"):
        panda = _panda(task)
        cell = cells.generate_cell(panda, "table", seed=0, goals=4)
        calls = [lambda g=g: solver.plan(panda, None, g, cell.scene, start_configuration=cell.start_configuration) for g in cell.goals]
        out.append(f"Panda {task} {_median_ms(calls):.1f} ms")
    print(f"{solver.__file__.rsplit('/solver/', 1)[0]}: " + ", ".join(out) + f"; kernels {compiled.mode()}")


if __name__ == "__main__":
    main()
