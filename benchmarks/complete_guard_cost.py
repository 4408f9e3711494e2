"""What the complete method's recovery guard costs: CPU time of complete plans of the held-out
scenes (planar3-100, 3 per obstacle count, seed 0: the first 24) with the guard at its 17 points and
without it (``GUARD_POINTS = 0``), alternating, the minimum of two runs per plan; the statuses must
agree (the guard changes an answer only when a recovery cannot be built).

Run: ``.venv/bin/python benchmarks/complete_guard_cost.py``"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import header  # noqa: E402
from workloads import planning_scenarios  # noqa: E402

import ftplan.solver.planning.complete as complete  # noqa: E402
from ftplan import solver  # noqa: E402
from ftplan.solver import PlanOptions, plan  # noqa: E402


def main() -> None:
    header("the complete method's recovery guard: CPU time with and without it")
    robot = solver.preset("planar3-100")
    cases = list(planning_scenarios(3, 0))[:24]
    points = complete.GUARD_POINTS
    cpu: dict[int, list[list[float]]] = {points: [], 0: []}
    status: dict[int, list[str]] = {points: [], 0: []}
    for rep in range(2):
        for gp in (points, 0):
            complete.GUARD_POINTS = gp
            row = []
            for _, xs, g, obs in cases:
                t = time.process_time()
                p = plan(robot, xs, g, obs, PlanOptions(method="complete", time_limit_s=60))
                row.append(time.process_time() - t)
                if rep == 0:
                    status[gp].append(p.status)
            cpu[gp].append(row)
    complete.GUARD_POINTS = points
    a, b = np.min(cpu[points], axis=0), np.min(cpu[0], axis=0)
    same = status[points] == status[0]
    print(f"{len(cases)} complete plans, {status[points].count('guaranteed')} guaranteed; statuses equal: {same}")
    print(f"CPU per plan, median: {np.median(a) * 1e3:.1f} ms with the guard ({points} points), {np.median(b) * 1e3:.1f} ms without; "
          f"median ratio {np.median(a / b):.2f}; total {a.sum():.2f} s vs {b.sum():.2f} s")
    sys.exit(0 if same else 1)


if __name__ == "__main__":
    main()
