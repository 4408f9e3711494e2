"""Compare two ``bench_panda_cells.py --json`` outputs problem by problem (kind, seed, goal, mode):
the goal vectors, the statuses and the manifold fractions (``Ms_nc_fraction``,
``Ms_obstacle_free_fraction``, ``Mg_obstacle_free_fraction``).  Prints every difference and the
status counts; exit 1 when a status or goal differs.

Run: ``.venv/bin/python benchmarks/compare_cell_statuses.py BEFORE.json AFTER.json``.
"""

from __future__ import annotations

import json
import sys
from collections import Counter

FRACTIONS = ("Ms_nc_fraction", "Ms_obstacle_free_fraction", "Mg_obstacle_free_fraction")


def main() -> int:
    if len(sys.argv) != 3:
        print(__doc__)
        return 2
    runs = [json.loads(open(p).read())["problems"] for p in sys.argv[1:]]
    key = lambda r: (r["kind"], r["seed"], r["goal"], r["mode"])  # noqa: E731
    before, after = ({key(r): r for r in rows} for rows in runs)
    bad = 0
    for k in sorted(before.keys() | after.keys()):
        a, b = before.get(k), after.get(k)
        if a is None or b is None:
            print(f"only in {'after' if a is None else 'before'}: {k}")
            bad += 1
            continue
        if a["status"] != b["status"] or a["goal_vector"] != b["goal_vector"]:
            print(f"status {k}: {a['status']} -> {b['status']}" + ("" if a["goal_vector"] == b["goal_vector"] else " (goal differs)"))
            bad += 1
        for f in FRACTIONS:
            if a.get(f) != b.get(f):
                print(f"  {f} {k}: {a.get(f)} -> {b.get(f)}")
    print(f"{len(before)} / {len(after)} problems; {bad} with a different status or goal")
    for name, rows in zip(("before", "after"), runs):
        print(f"{name}: {dict(Counter(r['status'] for r in rows))}")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
