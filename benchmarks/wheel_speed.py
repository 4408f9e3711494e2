"""Medians of the 002 protocol's plans (planar3-100, 40 scenarios of seed 7) and of Panda plans
from a table cell's start state, with the kernels' mode: run by ``benchmarks/bench_wheel.sh`` in
the checkout and in a fresh virtual environment holding the wheel."""

from __future__ import annotations

import statistics
import time

import numpy as np
from ftplan import solver
from ftplan.solver import cells, compiled
from ftplan.solver.study import draw_scenario


def _median_ms(calls, repeat: int = 3) -> float:
    for c in calls:  # warm: kernels loaded (or compiled)
        c()
    ts = []
    for _ in range(repeat):
        for c in calls:
            t0 = time.perf_counter()
            c()
            ts.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(ts)


def main() -> None:
    robot = solver.preset("planar3-100")
    rng = np.random.default_rng(7)
    planar = []
    for i in range(40):
        xs, g, c, r = draw_scenario(rng, i % 11)
        obs = solver.Obstacles(c.reshape(-1, 2), r)
        planar.append(lambda xs=xs, g=g, obs=obs: solver.plan(robot, xs, g, obs))
    panda = solver.preset("panda")
    cell = cells.generate_cell(panda, "table", seed=0, goals=4)
    pandas = [lambda g=g: solver.plan(panda, None, g, cell.scene, start_configuration=cell.start_configuration) for g in cell.goals]
    a = _median_ms(planar)
    b = _median_ms(pandas)
    print(f"  002 plans median {a:.1f} ms, Panda cell plans median {b:.1f} ms; kernels {compiled.mode()}: {compiled.status()[:120]}")


if __name__ == "__main__":
    main()
