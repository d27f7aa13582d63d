#!/bin/sh
# Builds the libFuzzer targets (tests/fuzz) with clang into a separate build
# directory and runs each for SECONDS (default 30), FUZZ_JOBS (default: the
# number of cores) at a time.
#
#   sh scripts/fuzz.sh [SECONDS] [TARGET...]      TARGET: candump dbc scan image_header config
#
# Each target starts from its committed seed corpus (tests/fuzz/corpus/<target>,
# read only) and keeps what it finds in $BUILD_DIR/corpus/<target>; crash,
# leak and timeout inputs go to $BUILD_DIR/artifacts/<target>/. Prints per
# target: executions, coverage (cov: edges, ft: features) and crashes. Exits 1
# if any target found a crash, leak or timeout (or failed to run).
# Environment: BUILD_DIR (default build-fuzz), CXX (default clang++-14 or clang++),
# BUILD_ONLY=1 (build the targets, run none: CI builds beside the test suite).
set -eu
cd "$(dirname "$0")/.."
SECONDS_PER_TARGET=${1:-30}
[ $# -gt 0 ] && shift
BUILD_DIR=${BUILD_DIR:-build-fuzz}
sh scripts/setup.sh >/dev/null  # clang-14 and libclang-rt-14-dev among them
if [ -z "${CXX:-}" ]; then
  if command -v clang++-14 >/dev/null 2>&1; then CXX=clang++-14; else CXX=clang++; fi
fi
case $SECONDS_PER_TARGET in
  ''|*[!0-9]*) echo "fuzz.sh: SECONDS must be a whole number, got '$SECONDS_PER_TARGET'" >&2; exit 2 ;;
esac

cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER="$CXX" \
  -DCOMBWATCH_FUZZ=ON -DCOMBWATCH_BUILD_TESTS=OFF >/dev/null
# Default: every target this compiler can build (tests/fuzz/CMakeLists.txt
# says which it leaves out and why).
TARGETS=${*:-$(cmake --build "$BUILD_DIR" --target help | sed -n 's/^\.\.\. fuzz_\([a-z_]*\)$/\1/p')}
BUILD_TARGETS=""
for t in $TARGETS; do BUILD_TARGETS="$BUILD_TARGETS fuzz_$t"; done
# shellcheck disable=SC2086 # one word per target
cmake --build "$BUILD_DIR" -j "$(nproc)" --target $BUILD_TARGETS
[ "${BUILD_ONLY:-0}" = 1 ] && exit 0

# A report from any sanitizer is a finding: stop at the first one.
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1:allocator_may_return_null=0}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-halt_on_error=1:abort_on_error=1:print_stacktrace=1}

# One target: its fuzzer for SECONDS_PER_TARGET, its exit status in logs/<target>.rc.
run_one() {
  t=$1
  bin="$BUILD_DIR/fuzz/fuzz_$t"
  rc=0
  "$bin" -max_total_time="$SECONDS_PER_TARGET" -timeout=10 -rss_limit_mb=2048 -max_len=65536 \
    -print_final_stats=1 -artifact_prefix="$BUILD_DIR/artifacts/$t/" "$BUILD_DIR/corpus/$t" "tests/fuzz/corpus/$t" \
    >"$BUILD_DIR/logs/$t.log" 2>&1 || rc=$?
  echo "$rc" >"$BUILD_DIR/logs/$t.rc"
}

# The targets run side by side, FUZZ_JOBS at a time (default: one per core);
# each fuzzer is one process on one core.
JOBS=${FUZZ_JOBS:-$(nproc)}
running=0
for t in $TARGETS; do
  seeds="tests/fuzz/corpus/$t"
  [ -d "$seeds" ] || { echo "fuzz.sh: no seed corpus $seeds" >&2; exit 1; }
  rm -rf "$BUILD_DIR/artifacts/$t" "$BUILD_DIR/logs/$t.rc"  # findings of an earlier run were reported then
  mkdir -p "$BUILD_DIR/corpus/$t" "$BUILD_DIR/artifacts/$t" "$BUILD_DIR/logs"
  echo "== fuzz_$t for ${SECONDS_PER_TARGET}s (log: $BUILD_DIR/logs/$t.log)"
  run_one "$t" &
  running=$((running + 1))
  if [ "$running" -ge "$JOBS" ]; then
    wait
    running=0
  fi
done
wait

status=0
SUMMARY=""
# libFuzzer's log lines can carry raw input bytes (a dictionary entry): read
# them byte-wise, or sed stops matching at the first invalid character.
LC_ALL=C
export LC_ALL
for t in $TARGETS; do
  log="$BUILD_DIR/logs/$t.log"
  artifacts="$BUILD_DIR/artifacts/$t"
  rc=$(cat "$BUILD_DIR/logs/$t.rc" 2>/dev/null || echo 1)
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -n 1)
  covline=$(grep -E '^#[0-9]+' "$log" | grep 'cov:' | tail -n 1 || true)
  cov=$(echo "$covline" | sed -n 's/.*cov: \([0-9]*\).*/\1/p')
  ft=$(echo "$covline" | sed -n 's/.*ft: \([0-9]*\).*/\1/p')
  crashes=$(find "$artifacts" -type f | wc -l)
  line="fuzz_$t: execs=${execs:-?} cov=${cov:-?} ft=${ft:-?} crashes=$crashes exit=$rc"
  echo "$line"
  SUMMARY="$SUMMARY$line
"
  if [ "$rc" -ne 0 ] || [ "$crashes" -ne 0 ]; then
    status=1
    grep -E 'ERROR: |SUMMARY: |runtime error|invariant' "$log" | head -n 5 || true
    find "$artifacts" -type f | sed 's/^/  artifact: /'
  fi
done
echo "== summary (${SECONDS_PER_TARGET}s per target, $JOBS at a time)"
printf '%s' "$SUMMARY"
exit $status
