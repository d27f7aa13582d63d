#!/bin/sh
# README command 2: set up, build and run the whole test suite with ctest.
# Tests that need ../shared/data skip when it is absent.
set -eu
cd "$(dirname "$0")/.."
sh scripts/build.sh
BUILD_DIR=${BUILD_DIR:-build}
ctest --test-dir "$BUILD_DIR" --output-on-failure -j "$(nproc)" --timeout 900
