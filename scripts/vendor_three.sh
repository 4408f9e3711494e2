#!/usr/bin/env bash
# Vendor three.js into service/static/vendor/ from the npm registry, pinned and reproducible:
# `npm ci` on scripts/vendor/package.json + package-lock.json (exact version, integrity hash) in a
# scratch folder, then only the files the viewer loads are copied, with three.js's MIT LICENSE and
# a VERSION file.  The copies are committed: a fresh clone needs no npm, and the page loads every
# file from our own server.  Run it again only to change the version (edit package.json, then
# `npm install --package-lock-only` in scripts/vendor/).
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
OUT="$ROOT/service/static/vendor"
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT
cp "$ROOT/scripts/vendor/package.json" "$ROOT/scripts/vendor/package-lock.json" "$WORK/"
(cd "$WORK" && npm ci --ignore-scripts --no-audit --no-fund --loglevel=error)
PKG="$WORK/node_modules/three"
VERSION="$(node -p "require('$PKG/package.json').version")"
mkdir -p "$OUT"
rm -f "$OUT"/*
# three.module.js imports ./three.core.js; OrbitControls.js imports the bare name "three", mapped
# to three.module.js by the import map of index.html
cp "$PKG/build/three.module.js" "$PKG/build/three.core.js" "$PKG/examples/jsm/controls/OrbitControls.js" "$OUT/"
cp "$PKG/LICENSE" "$OUT/LICENSE-three"
printf 'three %s (npm, MIT licence: LICENSE-three), vendored by scripts/vendor_three.sh\n' "$VERSION" > "$OUT/VERSION"
echo "vendored three $VERSION into ${OUT#"$ROOT"/}"
