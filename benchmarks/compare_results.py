"""Before/after check of a speed change: every plan response byte-identical except ``timings_ms``.

Plans ~200 held-out 002-protocol scenarios (planar3-100, seed 7, 18 per obstacle count 0..20: the
study and the benchmarks use seed 0) through the service's plan operation with the surface
included (method ``surface``; the first two of each count also with ``complete``), and the Panda
pose plans of :mod:`workloads`.  Per request it records the status and the SHA-256 of the
response JSON without ``timings_ms`` (statuses, reasons, paths, surfaces, statistics).

Run: ``.venv/bin/python benchmarks/compare_results.py --write benchmarks/reference/heldout.jsonl``
on the old code, ``... --check benchmarks/reference/heldout.jsonl`` on the new (exit 1 on any
difference).  ``FTPLAN_NO_CODEGEN=1`` checks the pure path.

The bits of a response depend on the CPU (numpy picks its SIMD kernels by the instruction set) and
on the versions of numpy, SciPy and CasADi, so write the reference with the old code on the machine
where you check.  ``benchmarks/reference/heldout.jsonl`` was written at commit 66d23e2 on an AMD
EPYC (2 cores, AVX2, no AVX-512; numpy 2.4.6, SciPy 1.17.1, CasADi 3.8.2).  The reference of the
earlier sessions, written on an Intel Xeon, differed from it in 3 of the 222 responses (two planar
surface plans and the Panda stick-model plan), with the same statuses.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import header  # noqa: E402
from ftplan.service import operations  # noqa: E402
from ftplan.service import schemas as S  # noqa: E402
from workloads import TABLE, panda_cases, planning_scenarios  # noqa: E402

SEED = 7
PER_COUNT = 18


def requests():
    for i, (count, xs, g, obs) in enumerate(planning_scenarios(PER_COUNT, SEED)):
        circles = [{"type": "circle", "center": c.tolist(), "radius": float(r)} for c, r in zip(obs.centers, obs.radii)]
        base = {"robot": {"preset": "planar3-100"}, "start": xs.tolist(), "goal": g.tolist(), "obstacles": circles}
        yield f"002-{count}-{i}-surface", {**base, "options": {"method": "surface", "include_surface": True, "time_limit_s": 120}}
        if i % PER_COUNT < 2:
            yield f"002-{count}-{i}-complete", {**base, "options": {"method": "complete", "time_limit_s": 120}}
    import yaml

    for label, robot, start, goal, obs, _ in panda_cases():
        base = {"start": start.tolist(), "goal": goal.tolist(), "options": {"include_surface": True, "time_limit_s": 60}}
        if robot.name == "panda":
            yield label, {**base, "robot": {"preset": "panda"}, "moveit_scene": yaml.safe_load(TABLE)}
        else:
            balls = [{"type": "sphere", "center": c.tolist(), "radius": float(r)} for c, r in zip(obs.centers, obs.radii)]
            yield label, {**base, "robot": {"preset": "panda-dh"}, "obstacles": balls}


def digest(req: dict) -> tuple[str, str]:
    resp = operations.plan_op(S.PlanRequest.model_validate(req)).model_dump(mode="json")
    resp.pop("timings_ms")
    return resp["status"], hashlib.sha256(json.dumps(resp, sort_keys=True).encode()).hexdigest()


def main() -> None:
    ap = argparse.ArgumentParser()
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", type=Path)
    g.add_argument("--check", type=Path)
    args = ap.parse_args()
    header("before/after: plan responses without timings_ms")
    rows = [{"id": k, "status": s, "sha256": h} for k, req in requests() for s, h in [digest(req)]]
    if args.write:
        args.write.write_text("".join(json.dumps(r) + "\n" for r in rows))
        print(f"wrote {len(rows)} digests to {args.write}")
        return
    ref = {r["id"]: r for r in map(json.loads, args.check.read_text().splitlines())}
    diff = [r for r in rows if ref.get(r["id"]) != r]
    statuses = {s: sum(r["status"] == s for r in rows) for s in sorted({r["status"] for r in rows})}
    print(f"{len(rows)} responses, statuses {statuses}; {len(diff)} differ from {args.check}")
    for r in diff[:20]:
        print(f"  {r['id']}: {ref.get(r['id'])} -> {r}")
    if diff or len(ref) != len(rows):
        sys.exit(1)


if __name__ == "__main__":
    main()
