"""Joint constraints (000, Sec. III; :func:`ftplan.solver.constraints.joint_constraints`) for the
Panda's position task (r = 4) and axis task (r = 2), one and three critical points, one thread.

The critical points are the flange task vectors of three configurations near the ready pose
(``POINTS``: the ready pose, the base turned by +-0.4 rad with small changes of the shoulder, elbow
and wrist), whose elbow ranges overlap, so that the three-point constraints are feasible.

Per case: the median, p10 and p90 wall time of ``--repeat`` calls after one warm-up call, and the
answer (feasible, certified, the constrained joints).  ``--method``: ``auto`` (the default: certified
paths for r >= 2), ``traced`` (the traced self-motion manifold, the only method before the paths
method; it refuses r > 2).  Run against a checkout without the ``method`` parameter (the code
before), the script times what that code does (traced for r <= 2, the position task refused).

    OMP_NUM_THREADS=1 taskset -c 1 .venv/bin/python benchmarks/joint_constraints_panda.py --repeat 5
    OMP_NUM_THREADS=1 taskset -c 1 .venv/bin/python benchmarks/joint_constraints_panda.py --method traced --repeat 1
    OMP_NUM_THREADS=1 taskset -c 1 .venv/bin/python benchmarks/joint_constraints_panda.py --scene --repeat 3
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import inspect  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
from _common import header  # noqa: E402

READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
#: ``--scene``: a plate above the arm and a wall beside it (centre, half extents) [m]
SCENE = [((0.3, 0.0, 0.95), (0.2, 0.3, 0.05)), ((0.0, 0.45, 0.5), (0.3, 0.05, 0.5))]
POINTS = np.array([READY, READY + [0.4, 0, 0, 0, 0, 0, 0.3], READY + [-0.4, 0.05, 0, 0.05, 0, 0, 0]])


def _warm_kernels(robot) -> str:
    """Compile (or load) the kernels the call uses, so that the timings are of the compiled path
    (the service's image carries them, ``ftplan kernels``); returns the path taken."""
    from ftplan.solver import kinematics
    from ftplan.solver.native import compiled

    kin = kinematics(robot)
    kin.warm()
    try:
        from ftplan.solver.manifolds.certificate import certificate
    except ImportError:
        try:  # the code before the certificate had its own module
            from ftplan.solver.manifolds.preimage import certificate
        except ImportError:  # the code before
            return kin.kernel_path()[0]
    compiled.kernel(certificate(robot).fn, wait=True, vector=True)
    return kin.kernel_path()[0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--method", default="auto", choices=("auto", "traced"))
    ap.add_argument("--tasks", default="position,axis")
    ap.add_argument("--counts", default="1,3")
    ap.add_argument("--scene", action="store_true", help="among two boxes (SCENE), with self-collision: the planner's clearance")
    args = ap.parse_args()
    from ftplan.solver import joint_constraints, kinematics, preset

    has_method = "method" in inspect.signature(joint_constraints).parameters
    header("Joint constraints of the Panda (000, Sec. III): one and three critical points")
    print(f"method: {args.method if has_method else 'the code before (no method parameter: traced, r <= 2)'}; "
          f"scene: {'two boxes (SCENE) and self-collision' if args.scene else 'none'}; "
          f"threads: OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']}; affinity: {sorted(os.sched_getaffinity(0))}; "
          f"load average {os.getloadavg()[0]:.1f}")
    print()
    print("| task | r | points | median s | p10 s | p90 s | runs | answer |")
    print("|---|---|---|---|---|---|---|---|")
    for task in args.tasks.split(","):
        robot = preset("panda", task)
        path = _warm_kernels(robot)
        pts = kinematics(robot).task_vector(POINTS)
        env = None
        if args.scene:
            from ftplan.solver.geometry.obstacles import Scene
            from ftplan.solver.geometry.shapes import Box
            from ftplan.solver.planning.common import Environment

            env = Environment(robot, Scene([Box(c, h) for c, h in SCENE], dim=3))
        for count in map(int, args.counts.split(",")):
            kw = {"method": args.method} if has_method else {}
            if env is not None:
                kw["env"] = env

            def call(robot=robot, pts=pts[:count], kw=kw):
                return joint_constraints(robot, pts, **kw)

            times, answer = [], ""
            try:
                jc = call()  # warm-up
                for _ in range(args.repeat):
                    t0 = time.perf_counter()
                    jc = call()
                    times.append(time.perf_counter() - t0)
                cons = [i for i, c in enumerate(getattr(jc, "constrained", []) or []) if c]
                answer = (f"feasible {jc.feasible}, certified {getattr(jc, 'certified', 'n/a')}, "
                          f"constrained joints {cons if has_method else 'n/a'}; kernels {path}")
            except Exception as exc:  # noqa: BLE001 - the code before refuses r > 2
                answer = f"refused: {type(exc).__name__}: {str(exc)[:90]}"
            if times:
                q = statistics.quantiles(times, n=10) if len(times) >= 2 else [times[0]] * 9
                print(f"| {task} | {robot.r} | {count} | {statistics.median(times):.3f} | {q[0]:.3f} | {q[-1]:.3f} | {len(times)} | {answer} |")
            else:
                print(f"| {task} | {robot.r} | {count} | - | - | - | 0 | {answer} |")
            sys.stdout.flush()


if __name__ == "__main__":
    main()
