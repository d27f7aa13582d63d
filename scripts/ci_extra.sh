#!/bin/sh
# The CI steps after the README test command (for .ci/run to call):
#   1. a brief libFuzzer run of every target (scripts/fuzz.sh, FUZZ_SECONDS each, default 30),
#   2. the test suite under AddressSanitizer + UBSan but its longest repeats
#      (scripts/sanitize.sh asan says which and why).
# Each step prints its wall time; the run fails if either step fails.
#
#   sh scripts/ci_extra.sh          # build what is missing, then run both steps
#   sh scripts/ci_extra.sh build    # only build both steps' targets (.ci/run does this
#                                   # beside the README test command)
#
# Set CI_EXTRA_SKIP="fuzz" or "asan" to leave a step out.
set -eu
cd "$(dirname "$0")/.."
FUZZ_SECONDS=${FUZZ_SECONDS:-30}
SKIP=${CI_EXTRA_SKIP:-}
MODE=${1:-run}
case $MODE in
  run) ;;
  build) BUILD_ONLY=1; export BUILD_ONLY ;;
  *) echo "usage: sh scripts/ci_extra.sh [build]" >&2; exit 2 ;;
esac
status=0

step() {
  name=$1
  shift
  case " $SKIP " in *" $name "*) echo "== ci_extra: $name skipped"; return 0 ;; esac
  start=$(date +%s)
  rc=0
  "$@" || rc=$?
  echo "== ci_extra: $name${BUILD_ONLY:+ build} took $(($(date +%s) - start)) s, exit $rc"
  [ "$rc" -eq 0 ] || status=1
}

step fuzz sh scripts/fuzz.sh "$FUZZ_SECONDS"
step asan sh scripts/sanitize.sh asan
exit $status
