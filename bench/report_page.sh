#!/bin/sh
# The report page of a 9000-frame scan (docs/report.md, "Size and speed"):
# its size, the time `combwatch report` takes, and in headless Chromium the
# time from navigation start to the page's script having drawn everything
# (#status data-ms) and to the end of the load event (read by a timing
# script added to a copy of the page), three runs each, with and without the
# map's mosaic preview.
#
#   sh bench/report_page.sh [BUILD_DIR]
set -eu
cd "$(dirname "$0")/.."
BUILD=${1:-build}
command -v chromium >/dev/null || { echo "report_page: chromium is not installed" >&2; exit 1; }
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
"$BUILD/combwatch" sim --preset small --seed 9 --dirty-patch 20,-5,60,20 --quiet --out "$WORK/small"  # some pairs fail
"$BUILD/combwatch" diagnose "$WORK/small" --out "$WORK/small-diag" --quiet
python3 bench/make_report_fixture.py "$WORK/small-diag/diagnostics.json" "$WORK/big"
timed() {  # DIR: a copy of DIR/index.html that records its load timing in <body data-t>
  sed 's#</body>#<script>addEventListener("load",function(){var n=performance.getEntriesByType("navigation")[0];document.body.setAttribute("data-t","dcl="+Math.round(n.domContentLoadedEventEnd)+" load="+Math.round(n.loadEventEnd||performance.now()));});</script></body>#' \
    "$1/index.html" > "$1/timed.html"
}
for variant in map nomap; do
  out="$WORK/report-$variant"
  args=""
  [ "$variant" = map ] && args="--map $WORK/big/map"
  start=$(date +%s.%N)
  "$BUILD/combwatch" report "$WORK/big/scan" "$WORK/big/diag" $args --out "$out" >/dev/null
  end=$(date +%s.%N)
  timed "$out"
  echo "== $variant: combwatch report $(awk "BEGIN{printf \"%.2f\", $end - $start}") s; index.html $(wc -c <"$out/index.html") bytes" \
       "$( [ -f "$out/mosaic-preview.jpg" ] && echo "; mosaic-preview.jpg $(wc -c <"$out/mosaic-preview.jpg") bytes")"
  for run in 1 2 3; do
    chromium --headless --no-sandbox --disable-gpu --no-first-run --user-data-dir="$WORK/profile" \
      --dump-dom "file://$out/timed.html" 2>/dev/null |
      grep -o 'data-t="[^"]*"\|data-ms="[^"]*"\|data-preview="[^"]*"\|data-errors="[^"]*"' | tr '\n' ' '
    echo
  done
done
