#!/usr/bin/env bash
# The wheel with prebuilt kernels against the editable checkout, on one machine in one run.
#   benchmarks/bench_wheel.sh        (after `make wheel`; prints the command, the machine, medians)
# A fresh virtual environment gets the wheel; both run benchmarks/wheel_speed.py, the wheel's with
# CC pointing nowhere (no compiler on PATH) and an empty kernel cache, the checkout's warm.
set -euo pipefail
cd "$(dirname "$0")/.."
wheel=$(ls dist/ftplan-*.whl | head -n 1)
venv=$(mktemp -d)/venv
python3 -m venv "$venv"
"$venv/bin/pip" install --quiet "$wheel" 2>/dev/null
echo "# wheel vs checkout: $wheel"
echo "machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(nproc) cores"
echo "checkout (editable, compiler on PATH, warm cache):"
.venv/bin/python benchmarks/wheel_speed.py
echo "wheel (fresh venv, CC=/nonexistent, empty cache):"
(here=$PWD; cd /tmp && CC=/nonexistent FTPLAN_CACHE_DIR="$(mktemp -d)" "$venv/bin/python" "$here/benchmarks/wheel_speed.py")
