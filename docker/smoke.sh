#!/usr/bin/env bash
# Container smoke test: build the image with podman (no Docker engine needed), start the service
# inside it with buildah (podman run does not work on these machines), wait for /livez, post a
# plan, check that the answer is guaranteed, stop.
#   docker/smoke.sh            (installs podman, buildah and debootstrap when missing)
set -euo pipefail
cd "$(dirname "$0")/.."
export STORAGE_DRIVER=vfs BUILDAH_ISOLATION=chroot
PORT=${SMOKE_PORT:-18000}
IMAGE=ftplan:smoke
BASE=localhost/bookworm-minbase:latest

need() { command -v "$1" >/dev/null 2>&1; }
if ! need podman || ! need buildah || ! need debootstrap; then
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq podman buildah debootstrap >/dev/null
fi

# 1. a base image from debootstrap (no registry is reachable)
if ! podman --storage-driver vfs image exists "$BASE"; then
  root=$(mktemp -d)
  chmod 755 "$root"  # mktemp makes it 0700: the image root must be traversable by the non-root user
  debootstrap --variant=minbase bookworm "$root" http://deb.debian.org/debian >/dev/null
  tar -C "$root" -c . | podman --storage-driver vfs import - "$BASE" >/dev/null
  rm -rf "$root"
fi

# Every run removes what it built (the tagged image and the build's intermediate images, about
# 2.7 GB a run with the vfs driver): runs on a shared machine filled its disk otherwise. A run that
# was killed before its cleanup leaves dangling images, which the next run prunes first.
prune() {
  podman --storage-driver vfs rmi -f "$IMAGE" >/dev/null 2>&1 || true
  podman --storage-driver vfs image prune -f >/dev/null 2>&1 || true
}
prune

# 2. the image
podman --storage-driver vfs build --isolation chroot --network host --format docker \
  --build-arg BASE_IMAGE="$BASE" --build-arg FTPLAN_GIT_COMMIT="$(git rev-parse HEAD 2>/dev/null || true)" \
  -v /etc/ssl/certs/ca-certificates.crt:/run/host-ca.crt:ro \
  -f docker/Dockerfile -t "$IMAGE" . >/tmp/ftplan-smoke-build.log 2>&1 || { tail -30 /tmp/ftplan-smoke-build.log; prune; exit 1; }

# 3. start the service inside it and talk to it on loopback
ctr=$(buildah --storage-driver vfs from "$IMAGE")
cleanup() {
  [ -n "${pid:-}" ] && kill "$pid" 2>/dev/null || true
  [ -n "${pid:-}" ] && wait "$pid" 2>/dev/null || true
  buildah --storage-driver vfs rm "$ctr" >/dev/null 2>&1 || true
  prune
}
trap cleanup EXIT
buildah --storage-driver vfs run --isolation chroot --network host "$ctr" -- \
  /opt/venv/bin/uvicorn ftplan.service.app:create_app --factory --host 127.0.0.1 --port "$PORT" >/tmp/ftplan-smoke-run.log 2>&1 &
pid=$!
for _ in $(seq 1 120); do
  curl -fsS "http://127.0.0.1:$PORT/livez" >/dev/null 2>&1 && break
  sleep 1
done
curl -fsS "http://127.0.0.1:$PORT/livez"
for _ in $(seq 1 120); do
  curl -fsS "http://127.0.0.1:$PORT/readyz" >/dev/null 2>&1 && break
  sleep 1
done
answer=$(curl -fsS -X POST "http://127.0.0.1:$PORT/v1/plans" -H 'content-type: application/json' \
  -d '{"robot": {"preset": "planar3-100"}, "start": [150, 0], "goal": [100, 120]}')
echo "$answer" | head -c 200; echo
echo "$answer" | grep -q '"status":"guaranteed"' || { echo "smoke: plan not guaranteed"; exit 1; }
version=$(curl -fsS "http://127.0.0.1:$PORT/v1/version")
echo "$version"
echo "$version" | grep -q '"version":"' || { echo "smoke: no version"; exit 1; }
echo "$version" | grep -q '"kernels":"compiled"' || { echo "smoke: the image does not run the compiled kernels"; exit 1; }

# a registered robot: stored in the image's data volume (FTPLAN_DATA_DIR, writable by the service's user) and used by id
reg=$(curl -fsS -X POST "http://127.0.0.1:$PORT/v1/robots" -H 'content-type: application/json' \
  -d '{"robot": {"type": "planar", "link_lengths": [1.0, 0.9, 0.8]}}')
rid=$(echo "$reg" | sed -n 's/.*"robot_id":"\([0-9a-f]*\)".*/\1/p')
[ -n "$rid" ] || { echo "smoke: registration failed: $reg"; exit 1; }
curl -fsS -X POST "http://127.0.0.1:$PORT/v1/plans" -H 'content-type: application/json' \
  -d "{\"robot\": {\"robot_id\": \"$rid\"}, \"start\": [1.5, 0.5], \"goal\": [-0.5, 1.6]}" | grep -q '"status":"' \
  || { echo "smoke: no plan for the registered robot"; exit 1; }
echo "smoke: registered robot $rid plans"

# the plan executed in MuJoCo inside the image (the [sim] extra is installed): joint 1 locks half-way
sim=$(curl -fsS -X POST "http://127.0.0.1:$PORT/v1/plans/simulate?time_limit_s=60" -H 'content-type: application/json' \
  -d '{"robot": {"preset": "planar3-100"}, "start": [150, 0], "goal": [100, 120], "simulation": {"failure": {"joint": 1, "at": 0.5}}}')
echo "$sim" | grep -q '"reached_goal":true' || { echo "smoke: the simulated recovery did not reach the goal: $(echo "$sim" | head -c 300)"; exit 1; }
echo "smoke: MuJoCo run reached the goal"

# 4. a Panda plan inside the container at most 1.5x the checkout's on this machine (medians of 5)
PANDA='{"robot": {"preset": "panda"}, "start_configuration": [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785], "goal": [0.33, 0.05, 0.55, 3.1416, 0.0, 0.0], "obstacles": [{"type": "box", "center": [0.5, 0.0, 0.1], "half_extents": [0.2, 0.3, 0.1]}]}'
inside=$(for _ in 1 2 3 4 5 6; do
  curl -fsS -o /dev/null -w '%{time_total}\n' -X POST "http://127.0.0.1:$PORT/v1/plans?time_limit_s=30" -H 'content-type: application/json' -d "$PANDA"
done | tail -n 5 | sort -n | sed -n 3p)
if [ -x .venv/bin/python ]; then
  outside=$(PANDA="$PANDA" .venv/bin/python - <<'PY'
import json, os, statistics, time
from ftplan.service import operations, schemas as S
req = S.PlanRequest.model_validate(json.loads(os.environ["PANDA"]))
operations.OPERATIONS["plan"][1](req)  # warm (and compile) first
ts = []
for _ in range(5):
    t0 = time.perf_counter(); operations.OPERATIONS["plan"][1](req); ts.append(time.perf_counter() - t0)
print(statistics.median(ts))
PY
)
  echo "smoke: Panda plan median ${inside} s in the container (HTTP), ${outside} s in the checkout (in process)"
  awk -v a="$inside" -v b="$outside" 'BEGIN { exit !(a <= 1.5 * b + 0.02) }' || { echo "smoke: the container is more than 1.5x slower"; exit 1; }
fi
echo "smoke: OK"
