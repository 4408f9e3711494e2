"""Guaranteed shares of a sphere-modelled Panda against the capsule preset, on the same scenes and goals.

Run: ``.venv/bin/python benchmarks/sphere_vs_capsule.py [--urdf SPHERES.urdf] [--srdf] [--seeds 0,1]``.
The sphere model is ``--urdf`` (a spherized Panda URDF with the preset's link names, e.g. as motion
planning benchmarks ship it), else one made from the preset's collision URDF (every cylinder a row of
spheres, tests/solver/robots/test_sphere_arms.py).  Without ``--srdf`` the sphere model gets the self-collision
defaults (no vendor SRDF), with it the Panda's SRDF.  Scenes: no obstacles and generated table,
shelf and bin cells; start: the ready pose; goals: tool positions 5-20 cm away in seeded random
directions (position task).  Printed: statuses per model, the sphere model's guaranteed share
relative to the capsule model's, and the reasons of the cases only the capsule model guarantees."""

from __future__ import annotations

import argparse
import collections
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import header, tests_module  # noqa: E402

from ftplan.solver import kinematics, preset, urdf_robot  # noqa: E402
from ftplan.solver.geometry.work_cells import generate_cell  # noqa: E402
from ftplan.solver.planning import PlanOptions, plan  # noqa: E402

READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--urdf", help="a spherized Panda URDF (default: made from the preset's collision URDF)")
    ap.add_argument("--srdf", action="store_true", help="give the sphere model the Panda's SRDF")
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--goals", type=int, default=4)
    args = ap.parse_args()
    if args.urdf:
        text = Path(args.urdf).read_text()
    else:
        sphere_panda = tests_module("test_sphere_arms").sphere_panda

        text = sphere_panda()[0]
    srdf = (ROOT / "solver" / "robots" / "data" / "panda" / "panda.srdf").read_text() if args.srdf else None
    sph = urdf_robot(text, "panda_link0", "panda_link8", task="position", srdf=srdf, name="panda-spheres")
    cap = preset("panda", "position")
    header(f"sphere vs capsule Panda: {args.urdf or 'spheres from the preset collision URDF'}, {'SRDF' if srdf else 'defaults'}")
    print(f"sphere model: {len(sph.element_link)} spheres, {len(sph.element_pairs)} checked pairs; capsule preset: "
          f"{len(cap.element_link)} elements, {len(cap.element_pairs)} pairs")
    kin = kinematics(cap)
    counts: dict[str, collections.Counter] = {"capsule": collections.Counter(), "spheres": collections.Counter()}
    lost, times = [], {"capsule": [], "spheres": []}
    for seed in [int(s) for s in args.seeds.split(",")]:
        rng = np.random.default_rng(seed)
        for kind in ("none", "table", "shelf", "bin"):
            scene = None if kind == "none" else generate_cell(cap, kind, seed).scene
            for _ in range(args.goals):
                d = rng.normal(size=3)
                goal = kin.task_vector(READY[None])[0] + rng.uniform(0.05, 0.2) * d / np.linalg.norm(d)
                got = {}
                for name, robot in (("capsule", cap), ("spheres", sph)):
                    t0 = time.perf_counter()
                    got[name] = plan(robot, None, goal, scene, PlanOptions(time_limit_s=60), start_configuration=READY)
                    times[name].append(time.perf_counter() - t0)
                    counts[name][got[name].status] += 1
                if got["capsule"].status == "guaranteed" and got["spheres"].status != "guaranteed":
                    lost.append(f"{kind} seed {seed}: {got['spheres'].reason[:140]}")
    for name, c in counts.items():
        print(f"{name:8s}: {dict(c)}; median plan {1e3 * float(np.median(times[name])):.0f} ms")
    share = counts["spheres"]["guaranteed"] / max(counts["capsule"]["guaranteed"], 1)
    print(f"sphere model guaranteed {counts['spheres']['guaranteed']} / capsule {counts['capsule']['guaranteed']} = {share:.0%}")
    for line in lost:
        print("  only the capsule model:", line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
