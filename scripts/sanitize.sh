#!/bin/sh
# Sanitizer runs of the test suite; any sanitizer report fails the run.
#
#   sh scripts/sanitize.sh asan   # AddressSanitizer + UBSan (+ LeakSanitizer), the suite but its longest repeats, in build-asan
#   sh scripts/sanitize.sh tsan   # ThreadSanitizer: the daemon, diagnostics, mapping and end-to-end tests, in build-tsan
#
# Suppressions live in scripts/sanitizers/ and are kept to what a library
# outside this repository needs (each entry says why).
# Environment: BUILD_DIR (default build-asan / build-tsan), CTEST_ARGS (extra ctest arguments),
# ASAN_EXCLUDE (a ctest -E regex; "" for the whole suite), BUILD_ONLY=1 (build, run no test).
set -eu
cd "$(dirname "$0")/.."
KIND=${1:-asan}
SUPP=$(pwd)/scripts/sanitizers
case $KIND in
  asan)
    SANITIZE=address,undefined
    BUILD_DIR=${BUILD_DIR:-build-asan}
    # What the suite runs: the test executables, the two binaries they
    # start, the fuzz corpus replayers (ALL_REPLAYS, one per corpus) and the
    # web libraries; not the benchmarks (register3d_bench alone compiles PCL
    # for minutes).
    TARGETS="ALL_TESTS ALL_REPLAYS combwatch combwatchd combwatch_web"
    # The whole suite but the tests whose cost is repetition or real-time
    # waiting: each repeats under ASan what a shorter test already runs
    # under it (the daemon's replay, fault and storage tests; the CLI's
    # diagnose and map on sim-can, damaged and BeesBook pairs), at two to
    # three times the normal run's wall time. CI keeps them in the normal
    # run. ASAN_EXCLUDE="" runs everything.
    #   DaemonSoak (50 scans), DaemonKill (20 power cuts), Alerts (a real
    #   Prometheus evaluating for minutes), slurm.* (a Slurm cluster per
    #   test), regression.beesbook-* (135-frame scans diagnosed and mapped),
    #   four register3d scenes that each run the whole search pipeline,
    #   every search round of it, several times over (the corridor, the
    #   colonnade, the room at two scales, the bunny's 20 starts); the
    #   pipeline stays under ASan in a real cut's rounds and restarts, the
    #   z-up scan, the no-overlap error and the command with its files;
    #   the BeesBook diagnoses of the carpet and of the sweep's affine-pull
    #   cuts and the BeesBook report page (66 s and 27 s under ASan, each
    #   the diagnose, map and report paths that the moderate BeesBook scan,
    #   the sim scans and the other report pages run under it).
    EXCLUDE=${ASAN_EXCLUDE-'DaemonSoak\.|DaemonKill\.|\.Alerts\.|^slurm\.|^regression\.beesbook|Register3dVerdict\.ACorridor|Register3dVerdict\.ASymmetricColonnade|Register3dVerdict\.AClearCase|Register3d\.ColonyRecoversTheBunnyCut|Beesbook\.BeeCarpetNeverReportsAWrongSuccess|Beesbook\.BeesThatPullTheAffinePartAreNotASuccess|ReportPage\.ABeesBookScansReportOpensCleanOverItsMosaic'}
    SELECT=${EXCLUDE:+-E $EXCLUDE}
    ;;
  tsan)
    SANITIZE=thread
    BUILD_DIR=${BUILD_DIR:-build-tsan}
    # The multi-threaded parts: the diagnosis stream and pair workers, the
    # daemon (config tests labelled daemon; its end-to-end tests, which run
    # combwatchd, labelled e2e with the CLI's), the mapping job's pair workers
    # and their shared frame cache.
    SELECT="-L daemon|diagnostics|e2e|mapping"
    TARGETS="combwatch_diagnostics_tests combwatch_daemon_tests combwatch_combwatchd_tests combwatch_e2e_tests combwatch_mapping_tests"
    ;;
  *)
    echo "usage: sh scripts/sanitize.sh asan|tsan" >&2
    exit 2
    ;;
esac

sh scripts/setup.sh
cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCOMBWATCH_SANITIZE=$SANITIZE >/dev/null
if [ -n "$TARGETS" ]; then
  # The named targets that exist in this checkout; ALL_TESTS: every *_tests
  # executable; ALL_REPLAYS: the replayer of every fuzz corpus (tests/fuzz/corpus/NAME: replay_NAME).
  HELP=$(cmake --build "$BUILD_DIR" --target help)
  EXISTING=""
  for t in $TARGETS; do
    if [ "$t" = ALL_TESTS ]; then
      EXISTING="$EXISTING $(echo "$HELP" | sed -n 's/^\.\.\. \(combwatch_[a-z0-9_]*_tests\)$/\1/p' | tr '\n' ' ')"
    elif [ "$t" = ALL_REPLAYS ]; then
      for corpus in tests/fuzz/corpus/*/; do
        r=replay_$(basename "$corpus")
        if echo "$HELP" | grep -q "^\.\.\. $r\$"; then EXISTING="$EXISTING $r"; fi
      done
    elif echo "$HELP" | grep -q "^\.\.\. $t\$"; then
      EXISTING="$EXISTING $t"
    fi
  done
  # shellcheck disable=SC2086 # one word per target
  cmake --build "$BUILD_DIR" -j "$(nproc)" --target $EXISTING
else
  cmake --build "$BUILD_DIR" -j "$(nproc)"
fi

[ "${BUILD_ONLY:-0}" = 1 ] && exit 0

# halt_on_error / abort_on_error: the first report ends the test process with
# a failure, so ctest fails; nothing is merely printed.
export ASAN_OPTIONS="halt_on_error=1:abort_on_error=1:detect_leaks=1:detect_stack_use_after_return=1:strict_string_checks=1:check_initialization_order=1"
export LSAN_OPTIONS="suppressions=$SUPP/lsan.supp:print_suppressions=0"
export UBSAN_OPTIONS="halt_on_error=1:abort_on_error=1:print_stacktrace=1:suppressions=$SUPP/ubsan.supp"
export TSAN_OPTIONS="halt_on_error=1:abort_on_error=1:second_deadlock_stack=1:suppressions=$SUPP/tsan.supp"

# shellcheck disable=SC2086 # SELECT and CTEST_ARGS are word lists
ctest --test-dir "$BUILD_DIR" --output-on-failure -j "$(nproc)" --timeout 1800 $SELECT ${CTEST_ARGS:-}
