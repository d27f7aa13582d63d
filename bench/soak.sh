#!/bin/sh
# Soak: N sim scans (default 50) replayed back to back through combwatchd as
# fast as it goes; after each scan, in the idle gap between scans, the
# daemon's resident memory (VmRSS), open file descriptors (/proc/PID/fd) and
# threads. Prints the per-scan table and the verdict of the flatness rule
# (tests/combwatchd/soak_test.cc: after 10 warm-up scans, the 10 before the
# last against the first 10: fds and threads exactly equal, peak RSS within
# max(16 MiB, 10 %));
# exits non-zero when a figure is not flat or a scan lacks its metrics or
# history row. It is the ctest case DaemonSoak.* with a chosen N.
#
# usage: bench/soak.sh BUILD_DIR [SCANS]
set -eu
BUILD=${1:?usage: bench/soak.sh BUILD_DIR [SCANS]}
SCANS=${2:-50}
case $SCANS in
  ''|*[!0-9]*) echo "soak.sh: SCANS must be a whole number, got '$SCANS'" >&2; exit 2 ;;
esac
[ "$SCANS" -ge 31 ] || { echo "soak.sh: SCANS must be at least 31 (10 warm-up + 2 windows of 10 + the last)" >&2; exit 2; }
TESTS="$BUILD/tests/combwatch_combwatchd_tests"
[ -x "$TESTS" ] || { echo "soak.sh: $TESTS not built (cmake --build $BUILD --target combwatch_combwatchd_tests)" >&2; exit 2; }
COMBWATCH_SOAK_SCANS=$SCANS exec "$TESTS" --gtest_filter='DaemonSoak.*' --gtest_color=no
