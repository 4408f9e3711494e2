#!/usr/bin/env bash
# schemathesis against a live ftplan (all operations, positive and negative generation, the five
# checks), 200 examples per operation by default.  Usage: benchmarks/fuzz_api.sh [examples] [seed]
set -euo pipefail
cd "$(dirname "$0")/.."
N=${1:-200}
SEED=${2:-1}
PORT=${FUZZ_PORT:-18090}
FTPLAN_WORKERS=2 FTPLAN_MAX_QUEUE=64 FTPLAN_LOG_LEVEL=WARNING .venv/bin/uvicorn ftplan.service.app:create_app --factory \
  --host 127.0.0.1 --port "$PORT" --log-level warning >/tmp/ftplan-fuzz-server.log 2>&1 &
srv=$!
trap 'kill $srv 2>/dev/null || true' EXIT
for _ in $(seq 1 240); do curl -fsS "http://127.0.0.1:$PORT/readyz" >/dev/null 2>&1 && break; sleep 0.5; done
echo "# schemathesis against ftplan"
echo "command: benchmarks/fuzz_api.sh $N $SEED"
echo "machine: $(.venv/bin/python -c 'import sys; sys.path.insert(0, "benchmarks"); from _common import machine; print(machine())')"
.venv/bin/schemathesis run openapi/openapi.json --url "http://127.0.0.1:$PORT" --mode all -n "$N" --seed "$SEED" \
  --checks not_a_server_error,status_code_conformance,content_type_conformance,response_schema_conformance,negative_data_rejection
