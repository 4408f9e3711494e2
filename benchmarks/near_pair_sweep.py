"""A longer run of the near-pair property test (``tests/solver/planning/test_guarantee_property.py``):
random start ~ goal pairs (uniform joint states, a joint at a limit, stretched, or a joint folded at
+-pi exactly or within 1e-9 / 1e-6), the goal 1e-9 to 3e-2 reach away; every guaranteed plan's path
and every joint's recovery at ``--points`` points checked by the test's own forward kinematics and
joint limits (``check_guarantee``).  With ``--no-guard`` the complete method answers without its
17-point recovery guard, so its recoveries are built by the grid argument alone.

Run: ``.venv/bin/python benchmarks/near_pair_sweep.py --seconds 600 --robots planar3,planar3-100,planar4 --no-guard``
(prints every failure with its start and goal, then the count).  Exit 1 on a failure."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "benchmarks"), str(ROOT / "tests")]
from _common import header, tests_module  # noqa: E402

METHODS = {"planar3": ("complete", "auto", "surface"), "planar3-100": ("complete", "auto", "surface"), "planar4": ("surface",),
           "urdf4": ("surface",)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--seconds", type=float, default=300.0)
    ap.add_argument("--robots", default="planar3,planar3-100,planar4", help=f"comma-separated, of {sorted(METHODS)}")
    ap.add_argument("--points", type=int, default=9)
    ap.add_argument("--no-guard", action="store_true", help="the complete method without its recovery guard")
    args = ap.parse_args()
    header("near pairs: every guaranteed plan's recoveries checked by the test's own kinematics")
    T = tests_module("test_guarantee_property")

    import ftplan.solver.planning.complete as complete
    from ftplan.solver import PlanOptions

    if args.no_guard:
        complete.GUARD_POINTS = 0
    names = args.robots.split(",")
    rng = np.random.default_rng(args.seed)
    deadline = time.time() + args.seconds
    n = bad = 0
    per: dict[str, int] = {}
    while time.time() < deadline:
        name = names[n % len(names)]
        robot, tip, limits = T._robot(name), T.ROBOTS[name][1], T.ROBOTS[name][2]
        box = [lim or (-np.pi, np.pi) for lim in limits]
        q = np.array([rng.uniform(lo, hi) for lo, hi in box])
        kind = rng.choice(["uniform", "at-limit", "at-limit", "stretched", "folded"])
        if kind == "at-limit":
            i = rng.integers(len(q))
            q[i] = box[i][rng.integers(2)]
        elif kind == "stretched":
            q[1:] *= rng.uniform(0, 0.05)
        elif kind == "folded":
            i = rng.integers(1, len(q))
            q[i] = rng.choice([-np.pi, np.pi]) * (1 - rng.choice([0, 1e-9, 1e-6]))
        s = tip(q)
        d = rng.normal(size=len(s))
        g = s + 10 ** rng.uniform(-9, -1.5) * robot.reach * d / np.linalg.norm(d)
        methods = METHODS[name]
        method = methods[(n // len(names)) % len(methods)]
        try:
            T.check_guarantee(robot, tip, limits, s, g, points=args.points, options=PlanOptions(method=method, time_limit_s=30))
        except Exception as exc:  # a false guarantee or a recovery that fails
            bad += 1
            print(f"FAIL {name} {method} {kind} start={s.tolist()!r} goal={g.tolist()!r} {type(exc).__name__}: {str(exc)[:200]}",
                  flush=True)
        per[f"{name}/{method}"] = per.get(f"{name}/{method}", 0) + 1
        n += 1
    print(f"{n} near pairs ({', '.join(f'{k} {v}' for k, v in sorted(per.items()))}); guard {'off' if args.no_guard else 'on'}; "
          f"{bad} failures")
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
