"""Locked-joint exclusion proofs (:mod:`ftplan.solver.planning.exclusion`) on the Panda's position
task (r = 4), on the pick goals of generated cells (:func:`ftplan.solver.geometry.work_cells.generate_cell`, as
``benchmarks/panda_redundant_cells.py`` makes them) from each cell's start configuration.

Per pick problem: the planner's answer before (the exclusion switched off, which is what
``plan_redundant`` answered for r >= 3 until now: never ``necessary_condition_failed``) and now,
and for every joint j locked at the start value the proof's outcome and time.  Printed: the table,
the share of pick problems now proven to fail the necessary condition, the share of the joints
without a goal configuration that are proven, medians and p90 of the proof times (proven and
not), the command and the machine.

    .venv/bin/python benchmarks/exclusion_panda.py --seeds 0,1 --goals 2
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from unittest import mock

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from _common import header  # noqa: E402

KINDS = ("table", "shelf", "bin", "wall")


def _plan(robot, cell, goal, excluding: bool):
    """The planner's status and the joints of its diagnosis, with the exclusion on, or off (its
    ``_excluded`` step and the split proofs answering None: the planner as it was for r >= 3)."""
    from ftplan.solver.planning import PlanOptions, plan, redundant

    opts = PlanOptions(method="surface", time_limit_s=30.0)
    off = lambda *a, **k: None  # noqa: E731
    with mock.patch.object(redundant, "_excluded", redundant._excluded if excluding else off), \
            mock.patch.object(redundant, "split_goal", redundant.split_goal if excluding else off):
        p = plan(robot, None, goal, cell.scene, opts, start_configuration=cell.start_configuration)
    failed = [f.joint for f in p.diagnosis.failed_joints] if p.diagnosis is not None else []
    return p.status, failed


def _proofs(robot, q0, goal, budget):
    """Per joint: (proof or None, seconds)."""
    from ftplan.solver.planning.exclusion import locked_unreachable

    out = []
    for j in range(robot.n):
        t0 = time.perf_counter()
        e = locked_unreachable(robot, j, float(q0[j]), goal, budget)
        out.append((e, time.perf_counter() - t0))
    return out


def _q(v: list[float], p: float) -> str:
    return f"{float(np.percentile(v, p)) * 1e3:.0f}" if v else "-"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--kinds", default=",".join(KINDS))
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--goals", type=int, default=2, help="goals per cell")
    ap.add_argument("--budget", type=float, default=2.0, help="time budget of one proof [s]")
    a = ap.parse_args()
    from ftplan.solver import preset
    from ftplan.solver.geometry.work_cells import generate_cell

    header("Locked-joint exclusion proofs, Panda position task (r = 4), pick goals of generated cells")
    robot = preset("panda", "position")
    print(f"load average at start {os.getloadavg()[0]:.1f}; proof budget {a.budget:g} s; planner method surface, 30 s")
    print()
    print("| cell | seed | goal | before: status (joints without a goal configuration) | now | proven joints (bound [m], ms) |")
    print("|---|---|---|---|---|---|")
    rows = []
    for kind in a.kinds.split(","):
        for seed in (int(s) for s in a.seeds.split(",")):
            cell = generate_cell(robot, kind, seed=seed, goals=a.goals)
            for gi, goal in enumerate(cell.goals):
                before, missing = _plan(robot, cell, goal, excluding=False)
                now, _ = _plan(robot, cell, goal, excluding=True)
                proofs = _proofs(robot, cell.start_configuration, goal, a.budget)
                rows.append((before, missing, now, proofs))
                shown = ", ".join(f"{j} ({e.bound:.3f}, {dt * 1e3:.0f})" for j, (e, dt) in enumerate(proofs) if e is not None) or "-"
                print(f"| {kind} | {seed} | {gi} | {before} ({', '.join(map(str, missing)) or '-'}) | {now} | {shown} |")
    summary(rows)


def summary(rows: list) -> None:
    n = len(rows)
    nc_before = sum(r[0] == "necessary_condition_failed" for r in rows)
    nc_now = sum(r[2] == "necessary_condition_failed" for r in rows)
    with_missing = [r for r in rows if r[1]]
    missing = [(j, r[3][j][0]) for r in with_missing for j in r[1]]
    proven_missing = sum(e is not None for _, e in missing)
    t_yes = [dt for r in rows for e, dt in r[3] if e is not None]
    t_no = [dt for r in rows for e, dt in r[3] if e is None]
    print()
    print(f"pick problems: {n}; necessary_condition_failed before {nc_before}/{n}, now {nc_now}/{n} "
          f"({100.0 * nc_now / max(n, 1):.0f} %)")
    now_missing = sum(r[2] == "necessary_condition_failed" for r in with_missing)
    print(f"problems with a joint without a goal configuration: {len(with_missing)}; now proven {now_missing}/{len(with_missing)}; "
          f"such joints proven {proven_missing}/{len(missing)}")
    print(f"proof attempts: {len(t_yes) + len(t_no)} (every joint of every problem), proven {len(t_yes)}")
    print(f"time of a proof [ms]: median {_q(t_yes, 50)}, p90 {_q(t_yes, 90)}; of a None answer: median {_q(t_no, 50)}, p90 {_q(t_no, 90)}")
    if t_yes:
        print(f"boxes of a proof: median {statistics.median(e.boxes for r in rows for e, _ in r[3] if e is not None):.0f}")


if __name__ == "__main__":
    main()
