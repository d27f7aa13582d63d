#!/bin/sh
# Set up (Debian packages) and build combwatch into ./build. Used by the demo
# and test scripts; safe to run again (incremental).
#
#   sh scripts/build.sh              # everything: binaries, tests, benchmarks
#   sh scripts/build.sh combwatch    # only these targets (the demo needs no test)
set -eu
cd "$(dirname "$0")/.."
sh scripts/setup.sh
BUILD_DIR=${BUILD_DIR:-build}
cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
if [ "$#" -gt 0 ]; then
  cmake --build "$BUILD_DIR" -j "$(nproc)" --target "$@"
else
  cmake --build "$BUILD_DIR" -j "$(nproc)"
fi
