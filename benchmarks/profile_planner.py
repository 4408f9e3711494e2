"""cProfile summaries (top 25 functions by cumulative time) of the planner's hot workloads.

Workloads: ``planning`` (the 002 protocol, planar3-100, ``--per-count`` scenarios per obstacle count
0..20, the surface method), ``core`` (tracing 200 planar3-100 manifolds at 2 deg and k_fm of 10,000
configurations of three robots), ``complete`` (``--per-count`` 002 scenarios at 20 obstacles, the
complete method) and ``panda`` (pose plans of the Panda: the DH stick model among
balls and the URDF collision model in the MoveIt table scene of ``examples/``).

Run: ``.venv/bin/python benchmarks/profile_planner.py --tag before [--per-count 20]``; writes
``benchmarks/profiles/<workload>-<tag>.txt``.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import header, machine  # noqa: E402
from workloads import complete_workload, core_workload, panda_workload, planning_workload  # noqa: E402

OUT = Path(__file__).resolve().parent / "profiles"


def profile(name: str, tag: str, fn) -> None:
    fn(warm=True)
    pr = cProfile.Profile()
    pr.enable()
    fn(warm=False)
    pr.disable()
    buf = io.StringIO()
    buf.write(f"# profile {name} ({tag})\ncommand: {' '.join(sys.argv)}\nmachine: {machine()}\n")
    buf.write(f"code path: {code_path()}\n\n")
    pstats.Stats(pr, stream=buf).sort_stats("cumulative").print_stats(25)
    root = str(Path(__file__).resolve().parent.parent) + "/"  # paths relative to the checkout
    text = "\n".join(line.rstrip().replace(root, "") for line in buf.getvalue().splitlines()) + "\n"
    OUT.mkdir(exist_ok=True)
    (OUT / f"{name}-{tag}.txt").write_text(text)
    print(text[:3000])


def code_path() -> str:
    try:
        from ftplan.solver.compiled import status
    except ImportError:
        return "pure (no compiled kernels in this version)"
    return status()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--tag", required=True)
    ap.add_argument("--per-count", type=int, default=20)
    ap.add_argument("--only", choices=("planning", "core", "panda", "complete"))
    args = ap.parse_args()
    header(f"cProfile summaries ({args.tag})")
    jobs = {
        "planning": lambda warm: planning_workload(2 if warm else args.per_count),
        "core": lambda warm: core_workload(10 if warm else 200),
        "panda": lambda warm: panda_workload(1),
        "complete": lambda warm: complete_workload(2 if warm else args.per_count),
    }
    for name, fn in jobs.items():
        if args.only in (None, name):
            profile(name, args.tag, fn)


if __name__ == "__main__":
    main()
