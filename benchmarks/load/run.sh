#!/usr/bin/env bash
# Bounded load test on loopback: uvicorn with 2 workers, locust headless, 32 users for 60 s on a
# mix of plan, recovery and self-motion requests; then the in-process throughput of the same
# requests, and the ratio.  Stops by itself.  Usage: benchmarks/load/run.sh [seconds] [users]
set -euo pipefail
cd "$(dirname "$0")/../.."
DUR=${1:-60}
USERS=${2:-32}
PORT=${LOAD_PORT:-18080}
BIN=.venv/bin
OUT=${LOAD_OUT:-/tmp/ftplan-load}
mkdir -p "$OUT"
FTPLAN_WORKERS=1 FTPLAN_MAX_QUEUE=16 FTPLAN_LOG_LEVEL=WARNING timeout $((DUR + 120)) \
  $BIN/uvicorn ftplan.service.app:create_app --factory --host 127.0.0.1 --port "$PORT" --workers 2 --log-level warning \
  >"$OUT/server.log" 2>&1 &
srv=$!
trap 'kill $srv 2>/dev/null || true' EXIT
for _ in $(seq 1 240); do curl -fsS "http://127.0.0.1:$PORT/readyz" >/dev/null 2>&1 && break; sleep 0.5; done
echo "# ftplan load test"
echo "command: benchmarks/load/run.sh $DUR $USERS"
echo "machine: $($BIN/python -c 'import sys; sys.path.insert(0, "benchmarks"); from _common import machine; print(machine())')"
echo "server:  uvicorn --workers 2, FTPLAN_WORKERS=1 solver process each, FTPLAN_MAX_QUEUE=16"
timeout $((DUR + 60)) $BIN/locust -f benchmarks/load/locustfile.py --headless -u "$USERS" -r 8 -t "${DUR}s" \
  --host "http://127.0.0.1:$PORT" --csv "$OUT/locust" --only-summary >"$OUT/locust.log" 2>&1 || true
$BIN/python - "$OUT" "$DUR" <<'PY'
import csv, sys, time, json
out, dur = sys.argv[1], float(sys.argv[2])
rows = list(csv.DictReader(open(f"{out}/locust_stats.csv")))
agg = next(r for r in rows if r["Name"] == "Aggregated")
served = {r["Name"]: r for r in rows if r["Name"] in ("plan", "recovery", "self-motion")}
rejected = sum(int(r["Request Count"]) for r in rows if r["Name"].endswith("[503]"))
total = int(agg["Request Count"]) - rejected  # answered with a result (200) or 409
fails = int(agg["Failure Count"])
print(f"requests: {total} answered ({rejected} deliberate 503s), errors other than 503: {fails}")
print(f"throughput: {total / dur:.1f} req/s (HTTP, answered)")
for name, r in served.items():
    print(f"  {name:<12} n={r['Request Count']:>6}  p50 {r['50%']:>6} ms  p99 {r['99%']:>6} ms")

sys.path.insert(0, "benchmarks/load")
import locustfile as lf
from ftplan.service import operations, schemas as S
mix = [("plan", S.PlanRequest, lf.PLANS), ("recovery", S.RecoveryRequest, lf.RECOVERIES), ("self-motion", S.SelfMotionRequest, lf.MOTIONS)]
weights = {"plan": 4, "recovery": 3, "self-motion": 3}
t0 = time.perf_counter(); n = 0
while time.perf_counter() - t0 < 20:
    for name, model, pool in mix:
        for _ in range(weights[name]):
            body = pool[n % len(pool)]
            try:
                operations.OPERATIONS[name][1](model.model_validate(body))
            except Exception:
                pass
            n += 1
rate = n / (time.perf_counter() - t0)
print(f"in-process: {rate:.1f} req/s on one core (same request mix)")
print(f"ratio HTTP / in-process: {total / dur / rate:.2f} (2 cores serve HTTP; 1 core in-process)")
sys.exit(1 if fails else 0)
PY
