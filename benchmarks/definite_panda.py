"""Definite answers on the Panda's position task (r = 4): pick goals of generated cells
(:func:`ftplan.solver.geometry.work_cells.generate_cell`, as ``benchmarks/exclusion_panda.py`` makes them) from
each cell's start configuration, the planner three ways:

- *no proofs*: the locked-joint exclusion and the split proofs off (the planner before either);
- *exclusion*: the exclusion on, the split proofs off (``benchmarks/results/exclusion-panda.txt``);
- *now*: both on (:mod:`ftplan.solver.planning.split`).

A definite answer is ``guaranteed`` or ``necessary_condition_failed`` with its proof named.  Every
claimed failure is searched independently (bounded least squares from 16 starts, scipy, over the
box the claim is about: the locked joint at its value, a cut joint at the cut, a side's range) and
counts as false if the search reaches the goal (to 1e-6 m).  Printed: the table, definite shares
and median plan times per mode, for the tuning seeds and, separately, the held-apart seeds.

    .venv/bin/python benchmarks/definite_panda.py --seeds 0,1,2,3 --heldout 4,5 --goals 2
    .venv/bin/python benchmarks/definite_panda.py --kinds wall --seeds 0 --heldout '' --time-limit 60

The split's proofs get shares of the time a plan has left, so ``--time-limit`` decides how hard
a cut can be proven.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import sys
import time
from unittest import mock

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from _common import header  # noqa: E402

KINDS = ("table", "shelf", "bin", "wall")
MODES = ("no proofs", "exclusion", "now")
DEFINITE = ("guaranteed", "necessary_condition_failed")


def _plan(robot, cell, goal, mode: str, limit: float):
    """(status, seconds, claims): claims the boxes (lo, hi) the failure claims are about."""
    from ftplan.solver.planning import PlanOptions, plan, redundant

    claims: list[tuple[np.ndarray, np.ndarray]] = []
    lo0, hi0 = robot.lower.copy(), robot.upper.copy()
    real_split = redundant.split_goal

    def split(*a, **k):
        got = real_split(*a, **k)
        if got is not None:
            q_s = a[1]
            lo, hi = lo0.copy(), hi0.copy()
            lo[got.joint] = hi[got.joint] = got.cut
            claims.append((lo, hi))
            for k_, below in ((got.low, True), (got.high, False)):
                if k_ != got.joint:
                    lo, hi = lo0.copy(), hi0.copy()
                    lo[k_] = hi[k_] = q_s[k_]
                    if below:
                        lo[got.joint] = got.cut
                    else:
                        hi[got.joint] = got.cut
                    claims.append((lo, hi))
        return got

    patches = [mock.patch.object(redundant, "split_goal", split if mode == "now" else (lambda *a, **k: None))]
    if mode == "no proofs":
        patches.append(mock.patch.object(redundant, "_excluded", lambda *a, **k: None))
    opts = PlanOptions(method="surface", time_limit_s=limit)
    t0 = time.perf_counter()
    with contextlib.ExitStack() as stack:
        for patch in patches:
            stack.enter_context(patch)
        p = plan(robot, None, goal, cell.scene, opts, start_configuration=cell.start_configuration)
    dt = time.perf_counter() - t0
    if p.status == "necessary_condition_failed" and not claims and p.diagnosis is not None:
        for f in p.diagnosis.failed_joints:
            if f.reason == "unreachable":
                lo, hi = lo0.copy(), hi0.copy()
                lo[f.joint] = hi[f.joint] = f.locked_value_rad
                claims.append((lo, hi))
    return p.status, dt, claims


def _reached(robot, goal, lo, hi) -> float:
    """The least distance from the goal that bounded least squares finds over the box (16 starts)."""
    from scipy.optimize import least_squares

    from ftplan.solver.kinematics.model import kinematics

    kin = kinematics(robot)
    x = np.asarray(goal, float)
    free = np.flatnonzero(hi > lo)
    rng = np.random.default_rng(0)

    def full(z):
        q = lo.copy()
        q[free] = z
        return q

    best = np.inf
    for z0 in rng.uniform(lo[free], hi[free], (16, len(free))):
        fit = least_squares(lambda z: kin.task_vector(full(z)[None])[0] - x, z0, bounds=(lo[free], hi[free]), xtol=1e-12, ftol=1e-12,
                            max_nfev=300)
        best = min(best, float(np.linalg.norm(fit.fun)))
    return best


def run(robot, kinds, seeds, goals, limit):
    from ftplan.solver.geometry.work_cells import generate_cell

    rows = []
    for kind in kinds:
        for seed in seeds:
            cell = generate_cell(robot, kind, seed=seed, goals=goals)
            for gi, goal in enumerate(cell.goals):
                got = {m: _plan(robot, cell, goal, m, limit) for m in MODES}
                status, _, claims = got["now"]
                false = sum(_reached(robot, goal, lo, hi) < 1e-6 for lo, hi in claims)
                rows.append((kind, seed, gi, got, false, len(claims)))
                print(f"| {kind} | {seed} | {gi} | " + " | ".join(f"{got[m][0]} ({got[m][1]:.1f} s)" for m in MODES)
                      + f" | {len(claims)} searched, {false} reached |", flush=True)
    return rows


def summary(label: str, rows) -> None:
    n = len(rows)
    print(f"\n{label}: {n} pick problems")
    for m in MODES:
        d = sum(r[3][m][0] in DEFINITE for r in rows)
        g = sum(r[3][m][0] == "guaranteed" for r in rows)
        t = [r[3][m][1] for r in rows]
        print(f"- {m}: definite {d}/{n} ({100.0 * d / max(n, 1):.0f} %; guaranteed {g}), plan time median {statistics.median(t):.2f} s, "
              f"max {max(t):.2f} s")
    print(f"- claims of 'now' searched independently: {sum(r[5] for r in rows)}, reached (false): {sum(r[4] for r in rows)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--kinds", default=",".join(KINDS))
    ap.add_argument("--seeds", default="0,1,2,3")
    ap.add_argument("--heldout", default="4,5", help="seeds not used for tuning, reported apart ('' for none)")
    ap.add_argument("--goals", type=int, default=2, help="goals per cell")
    ap.add_argument("--time-limit", type=float, default=30.0, help="the plans' time limit [s]")
    a = ap.parse_args()
    from ftplan.solver import preset

    header("Definite answers, Panda position task (r = 4), pick goals of generated cells")
    robot = preset("panda", "position")
    print(f"load average at start {os.getloadavg()[0]:.1f}; planner method surface, {a.time_limit:g} s")
    print()
    print("| cell | seed | goal | " + " | ".join(MODES) + " | claims of 'now' |")
    print("|---|---|---|" + "---|" * len(MODES) + "---|")
    kinds = a.kinds.split(",")
    tuned = run(robot, kinds, [int(s) for s in a.seeds.split(",")], a.goals, a.time_limit)
    held = run(robot, kinds, [int(s) for s in a.heldout.split(",") if s], a.goals, a.time_limit) if a.heldout else []
    summary(f"tuning seeds {a.seeds}", tuned)
    if held:
        summary(f"held-apart seeds {a.heldout}", held)


if __name__ == "__main__":
    main()
