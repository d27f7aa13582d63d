#!/bin/sh
# promtool check rules on the shipped alert rules, then every rule unit test
# in tests/metrics/*.test.yml. Exit 77 (ctest: skipped) without promtool.
set -eu
SRC=${1:?usage: check_rules.sh SOURCE_DIR}
if ! command -v promtool >/dev/null 2>&1; then
  echo "promtool not installed: skipped"
  exit 77
fi
promtool check rules "$SRC/diagnostics/alerts/combwatch.rules.yml"
# The unit tests are generated from the rules (every alert has one): current?
python3 "$SRC/tests/metrics/make_rules_test.py" --check
cd "$SRC/tests/metrics"
for t in *.test.yml; do
  echo "== $t"
  promtool test rules "$t"
done
