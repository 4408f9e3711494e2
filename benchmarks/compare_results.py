"""Before/after check of a change: every plan response's status identical, and how many responses
differ in any byte (``timings_ms`` aside) reported; ``--strict`` also fails on those.

Plans ~200 held-out 002-protocol scenarios (planar3-100, seed 7, 18 per obstacle count 0..20: the
study and the benchmarks use seed 0) through the service's plan operation with the surface
included (method ``surface``; the first two of each count also with ``complete``), and the Panda
pose plans of :mod:`workloads`, and plans from a start joint state
(:func:`start_configuration_requests`).  Per request it records the status and the SHA-256 of the
response JSON without ``timings_ms`` and the plan token (statuses, reasons, paths, surfaces,
statistics; a token holds the time it was issued, so its bytes differ on every run).

Run: ``.venv/bin/python benchmarks/compare_results.py --write benchmarks/reference/heldout.jsonl``
on the old code, ``... --check benchmarks/reference/heldout.jsonl`` on the new (exit 1 on a
different status or a missing response; with ``--strict`` on any difference).  ``FTPLAN_NO_CODEGEN=1``
checks the pure path.  The compiled and pure paths agree in status and in numbers to rounding, not
bit for bit (docs/native-code.md), so a response's digest may differ between the paths, machines
and versions while its status may not.

The bits of a response depend on the CPU (numpy picks its SIMD kernels by the instruction set) and
on the versions of numpy, SciPy and CasADi, so write the reference with the old code on the machine
where you check.  ``benchmarks/reference/heldout.jsonl`` was written at commit 70ed770 on an AMD
EPYC (2 cores, AVX-512; numpy 2.4.6, SciPy 1.17.1, CasADi 3.8.2), the kernels at x86-64-v3.  Against
the reference before it (commit 842b94b, same machine) the statuses of all 257 responses were equal
and 85 responses differed in bytes (fields added since, such as the failed joint's name).
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import header  # noqa: E402
from workloads import TABLE, panda_cases, planning_scenarios  # noqa: E402

from ftplan.service import operations  # noqa: E402
from ftplan.service import schemas as S  # noqa: E402

SEED = 7
PER_COUNT = 18


def _circles(obs) -> list[dict]:
    """The discs of ``obs`` as the plan request's circle obstacles."""
    return [{"type": "circle", "center": c.tolist(), "radius": float(r)} for c, r in zip(obs.centers, obs.radii)]


def requests():
    for i, (count, xs, g, obs) in enumerate(planning_scenarios(PER_COUNT, SEED)):
        circles = _circles(obs)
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


def start_configuration_requests():
    """Plans from a joint state, where a start failing the necessary condition gets a repositioning
    suggestion (and, with option ``reposition``, a plan through it): per obstacle count the first
    two held-out scenarios from a collision-free sample a third of the way along M_s (the second with
    ``reposition``), two starts whose repositioning is proven (suggested, and planned through), and
    the Panda (URDF model) from the start joint state of generated cells (four kinds, seeds 0-2) to
    the short move of ``bench_panda_cells.py`` (0.15 rad)."""
    import numpy as np
    from bench_panda_cells import short_goals

    from ftplan.solver import preset, self_motion
    from ftplan.solver.geometry.work_cells import CELL_KINDS, generate_cell
    from ftplan.solver.planning.common import Environment

    planar = preset("planar3-100")
    for i, (count, xs, g, obs) in enumerate(planning_scenarios(PER_COUNT, SEED)):
        if i % PER_COUNT >= 2:
            continue
        S_all = np.concatenate([c.samples for c in self_motion(planar, xs).components])
        free = np.flatnonzero(Environment(planar, obs).clearance(S_all) > 0)
        free = free[free >= len(S_all) // 3]
        if not len(free):
            continue
        circles = _circles(obs)
        req = {"robot": {"preset": "planar3-100"}, "start_configuration": S_all[free[0]].tolist(), "goal": g.tolist(),
               "obstacles": circles, "options": {"method": "surface", "include_surface": True, "time_limit_s": 120,
                                                 "reposition": i % PER_COUNT == 1}}
        yield f"002-{count}-{i}-configuration", req
    # two starts whose self-motion to a guaranteed plan is proven covered (option reposition plans through it)
    covered = [
        ([-1.1247486517217227, 2.838544950529673, -1.8015425799577636], [95.40596770374344, -44.21849372677167],
         [[21.281522569669107, -94.84383391364409]]),
        ([-0.43018294640814037, 2.167977555545686, -2.34314601854764], [74.55140269877984, 141.8054764882287],
         [[-19.225178083837562, 118.99347507252355], [-141.40663586982816, 221.9410717925702]]),
    ]
    for k, (q0, goal, centres) in enumerate(covered):
        for through in (False, True):
            req = {"robot": {"preset": "planar3-100"}, "start_configuration": q0, "goal": goal,
                   "obstacles": [{"type": "circle", "center": c, "radius": 20.0} for c in centres],
                   "options": {"method": "surface", "include_surface": True, "reposition": through}}
            yield f"reposition-{k}-{'applied' if through else 'suggested'}", req
    panda = preset("panda")
    for kind in CELL_KINDS:
        for seed in (0, 1, 2):
            cell = generate_cell(panda, kind, seed, 1)
            goal = short_goals(panda, cell, 1, 0.15, np.random.default_rng([seed, 7]))[0]
            spec = {"robot": {"preset": "panda"}, "kind": kind, "seed": seed, "goals": 1}
            body = operations.cell_op(S.CellRequest.model_validate(spec))
            req = {"robot": {"preset": "panda"}, "start_configuration": cell.start_configuration.tolist(), "goal": goal.tolist(),
                   "obstacles": body.model_dump(mode="json")["obstacles"], "options": {"include_surface": True, "time_limit_s": 60}}
            yield f"cell-{kind}-{seed}-configuration", req


def digest(req: dict) -> tuple[str, str]:
    resp = operations.plan_op(S.PlanRequest.model_validate(req)).model_dump(mode="json")
    resp.pop("timings_ms")
    for key in ("plan_token", "plan_token_reason"):  # a token holds its issue time and expiry: never the same bytes twice
        resp.pop(key, None)
    return resp["status"], hashlib.sha256(json.dumps(resp, sort_keys=True).encode()).hexdigest()


def main() -> None:
    ap = argparse.ArgumentParser()
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", type=Path)
    g.add_argument("--check", type=Path)
    ap.add_argument("--strict", action="store_true", help="with --check: fail on any byte of difference, not only on statuses")
    args = ap.parse_args()
    header("before/after: plan responses without timings_ms")
    reqs = itertools.chain(requests(), start_configuration_requests())
    rows = [{"id": k, "status": s, "sha256": h} for k, req in reqs for s, h in [digest(req)]]
    if args.write:
        args.write.write_text("".join(json.dumps(r) + "\n" for r in rows))
        print(f"wrote {len(rows)} digests to {args.write}")
        return
    ref = {r["id"]: r for r in map(json.loads, args.check.read_text().splitlines())}
    diff = [r for r in rows if ref.get(r["id"]) != r]
    status_diff = [r for r in rows if (ref.get(r["id"]) or {}).get("status") != r["status"]]
    statuses = {s: sum(r["status"] == s for r in rows) for s in sorted({r["status"] for r in rows})}
    print(f"{len(rows)} responses, statuses {statuses}; {len(status_diff)} statuses and {len(diff)} responses differ from {args.check}")
    for r in (status_diff + [r for r in diff if r not in status_diff])[:20]:
        print(f"  {r['id']}: {ref.get(r['id'])} -> {r}")
    if status_diff or len(ref) != len(rows) or (args.strict and diff):
        sys.exit(1)


if __name__ == "__main__":
    main()
