#!/bin/sh
# README command 1: set up, build, simulate a small scan, diagnose it and print
# the health report, then compare it with the simulator's truth.
set -eu
cd "$(dirname "$0")/.."
sh scripts/build.sh combwatch  # what the demo runs, not the test suite
BUILD_DIR=${BUILD_DIR:-build}
OUT=${OUT:-$BUILD_DIR/demo}
rm -rf "$OUT"
mkdir -p "$OUT"
"$BUILD_DIR/combwatch" sim --preset small --out "$OUT/scan"
echo
"$BUILD_DIR/combwatch" diagnose "$OUT/scan" --out "$OUT/diagnosis"
echo
echo "against the simulator's truth:"
"$BUILD_DIR/combwatch" evaluate "$OUT/scan" "$OUT/diagnosis"
echo
echo "diagnostics.json: $OUT/diagnosis/diagnostics.json"
