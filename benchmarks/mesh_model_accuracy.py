"""Mesh collision models against the meshes themselves: named poses, random configurations, plan times.

Run: ``python benchmarks/mesh_model_accuracy.py [--samples 2000] [--fits slabs,split] [--no-plans]``
(needs python-fcl, the ``dev`` extra).  Arms: the ``xarm7`` preset's URDF with its SRDF, and the
two mesh arms of tests/mesh_arms.py (trimesh cylinders, no SRDF: the self-collision defaults);
each built with every ``mesh_fit``.  For each: the number of elements and checked pairs and the
build time; the named poses (the SRDF's group states; the mesh arms: the zero state) with their
model clearance (the smallest over the checked pairs of the capsule distance) and exact mesh
clearance (python-fcl's distance between the two meshes' BVH models, smallest over the link pairs
the model checks); then ``--samples`` seeded uniform random configurations: the share with exact
clearance >= 5 mm, the share of those the model accepts (model clearance > 0), and how many
configurations have a model clearance above the exact one (never, for a conservative model).
Plan times (:func:`plan_times`): the xArm 7 in the generated table cell of seed 0 (its start and four
goals, each model its own cell), pose and position tasks; and eight nearby position goals from one
start, median over the goals (a plan stopped by the time limit counts as ``time_budget``, its time the
time it took to stop).
"""

from __future__ import annotations

import argparse
import base64
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import header  # noqa: E402

from ftplan.solver import urdf_robot  # noqa: E402
from ftplan.solver.errors import TimeBudgetExceededError  # noqa: E402
from ftplan.solver.geometry.self_distance import min_pair_clearance  # noqa: E402
from ftplan.solver.geometry.work_cells import generate_cell  # noqa: E402
from ftplan.solver.planning import PlanOptions, plan  # noqa: E402
from ftplan.solver.robots.urdf import collision_meshes  # noqa: E402
from ftplan.solver.robots.urdf_parse import group_states  # noqa: E402

DATA = ROOT / "solver" / "robots" / "data"
#: the exact clearance a configuration needs to count as clearly free [m]
CLEAR = 0.005
#: the planner's time limit per plan [s] (a plan stopped by it counts as ``time_budget``)
TIME_LIMIT_S = 120


class ExactSelf:
    """Exact self-clearance of an arm's collision meshes: python-fcl distances between the BVH models of
    every link pair the robot's model checks (smallest over them; 0 or less: touching)."""

    def __init__(self, robot, meshes):
        import fcl

        self.fcl = fcl
        self.robot = robot
        self.objects = {}
        for link, body, V, F in meshes:
            m = fcl.BVHModel()
            m.beginModel(len(V), len(F))
            m.addSubModel(np.asarray(V, dtype=float), np.asarray(F, dtype=np.int64))
            m.endModel()
            self.objects.setdefault(link, []).append((body, fcl.CollisionObject(m, fcl.Transform())))
        el = robot.element_link
        self.pairs = sorted({tuple(sorted((el[i], el[j]))) for i, j in robot.element_pairs})
        missing = {x for p in self.pairs for x in p} - set(self.objects)
        if missing:
            raise ValueError(f"links without meshes in checked pairs: {sorted(missing)}")

    def clearance(self, q) -> float:
        T = self.robot.body_frames(np.asarray(q, dtype=float)[None])[0]
        for objs in self.objects.values():
            for b, o in objs:
                o.setTransform(self.fcl.Transform(T[b, :3, :3], T[b, :3, 3]))
        best = np.inf
        for a, c in self.pairs:
            for _, oa in self.objects[a]:
                for _, oc in self.objects[c]:
                    best = min(best, self.fcl.distance(oa, oc, self.fcl.DistanceRequest(), self.fcl.DistanceResult()))
        return float(best)


def model_clearance(robot, Q) -> np.ndarray:
    m = robot.collision_model()
    return min_pair_clearance(robot.collision_segments(np.atleast_2d(np.asarray(Q, dtype=float))), m.pairs, np.asarray(m.radius))


def random_configurations(robot, k: int, seed: int = 0) -> np.ndarray:
    lo = np.where(robot.continuous, -np.pi, robot.lower)
    hi = np.where(robot.continuous, np.pi, robot.upper)
    return np.random.default_rng(seed).uniform(lo, hi, (k, robot.n))


def arms():
    """(name, urdf kwargs, named poses {name: q}) of the measured arms."""
    from mesh_arms import ARM6, ARM7, arm_urdf

    urdf, srdf = (DATA / "xarm7" / "xarm7.urdf").read_text(), (DATA / "xarm7" / "xarm7.srdf").read_text()
    xarm = {"urdf": urdf, "base_link": "link_base", "tip_link": "link_eef", "srdf": srdf, "mesh_dir": str(DATA / "xarm7")}
    out = [("xarm7 (SRDF)", xarm, group_states(srdf))]
    for name, chain in (("mesh arm 7", ARM7), ("mesh arm 6", ARM6)):
        text, meshes = arm_urdf(chain)
        kw = {"urdf": text, "base_link": "base", "tip_link": f"l{len(chain)}", "meshes": {k: base64.b64decode(v) for k, v in meshes.items()}}
        out.append((name, kw, {"zero": {f"j{i + 1}": 0.0 for i in range(len(chain))}}))
    return out


def measure(name: str, kw: dict, named: dict, fit: str, samples: int) -> None:
    t0 = time.perf_counter()
    robot = urdf_robot(**kw, task="position", mesh_fit=fit)
    built = time.perf_counter() - t0
    exact = ExactSelf(robot, collision_meshes(kw["urdf"], kw["base_link"], kw["tip_link"], kw.get("mesh_dir"), kw.get("meshes")))
    print(f"\n## {name}, mesh_fit={fit!r}: {len(robot.element_link)} elements, {len(robot.element_pairs)} checked element pairs "
          f"({len(exact.pairs)} link pairs), built in {built:.1f} s")
    for pose, values in named.items():
        q = np.array([values.get(j, 0.0) for j in robot.joint_names])
        print(f"  named pose {pose!r}: model clearance {model_clearance(robot, q)[0] * 1e3:+.1f} mm, exact {exact.clearance(q) * 1e3:+.1f} mm")
    Q = random_configurations(robot, samples)
    E = np.array([exact.clearance(q) for q in Q])
    M = model_clearance(robot, Q)
    clear = E >= CLEAR
    print(f"  {samples} random configurations: exact >= {CLEAR * 1e3:.0f} mm {clear.mean():.1%} ({clear.sum()}); "
          f"of those the model accepts {np.mean(M[clear] > 0):.2%} ({np.sum(M[clear] > 0)}); "
          f"model free {np.mean(M > 0):.1%}; model above exact (optimistic): {int(np.sum(M > E + 1e-9))}")


def plan_times(fits: list[str]) -> None:
    """Plan times of the xArm 7 per model: the generated table cell of seed 0 (each model its own cell,
    its start and four goals; pose and position tasks), and, in the slab model's cell for every model
    (its start free in each), eight position goals 5-20 cm from the start's tool point in seeded
    random directions."""
    from ftplan.solver import kinematics

    kw = arms()[0][1]
    robots = {(fit, task): urdf_robot(**kw, task=task, mesh_fit=fit, name="xarm7") for fit in fits for task in ("pose", "position")}

    def run(robot, scene, q0, goals) -> str:
        times, statuses = [], []
        for g in goals:
            t0 = time.perf_counter()
            try:
                statuses.append(plan(robot, None, g, scene, PlanOptions(time_limit_s=TIME_LIMIT_S), start_configuration=q0).status)
            except TimeBudgetExceededError:
                statuses.append("time_budget")
            times.append(time.perf_counter() - t0)
        counts = {s: statuses.count(s) for s in dict.fromkeys(statuses)}
        return (f"plan median {statistics.median(times):.2f} s (times {', '.join(f'{t:.2f}' for t in times)} s); "
                + ", ".join(f"{k} {v}" for k, v in counts.items()))

    print(f"\n## plan times: generated table cell of seed 0 (each model its own cell), time limit {TIME_LIMIT_S} s")
    for (fit, task), robot in robots.items():
        cell = generate_cell(robot, "table", 0)
        print(f"  xarm7 {task:8s} mesh_fit={fit!r}: {run(robot, cell.scene, cell.start_configuration, cell.goals)}")
    base = robots[(fits[0], "position")]
    cell = generate_cell(base, "table", 0)
    q0 = cell.start_configuration
    rng = np.random.default_rng(1)
    d = rng.normal(size=(8, 3))
    tip = kinematics(base).task_vector(q0[None])[0]
    goals = tip + rng.uniform(0.05, 0.2, (8, 1)) * d / np.linalg.norm(d, axis=1, keepdims=True)
    print(f"\n## plan times: the {fits[0]!r} model's table cell of seed 0 for every model, 8 position goals 5-20 cm away")
    for fit in fits:
        robot = robots[(fit, "position")]
        print(f"  xarm7 position mesh_fit={fit!r} (start clearance {model_clearance(robot, q0)[0] * 1e3:+.1f} mm): "
              f"{run(robot, cell.scene, q0, goals)}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=2000)
    ap.add_argument("--fits", default="slabs,split")
    ap.add_argument("--no-plans", action="store_true")
    ap.add_argument("--plans-only", action="store_true")
    args = ap.parse_args()
    fits = args.fits.split(",")
    header("mesh collision models against exact mesh distances (python-fcl)")
    for name, kw, named in [] if args.plans_only else arms():
        for fit in fits:
            measure(name, kw, named, fit, args.samples)
    if not args.no_plans:
        plan_times(fits)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
