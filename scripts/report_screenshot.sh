#!/bin/sh
# The screenshot in docs/report.md: a BeesBook scan (real comb, moving bees)
# diagnosed, mapped and reported (without the mosaic under the footprints,
# below), opened in headless Chromium.
#
#   sh scripts/report_screenshot.sh [BUILD_DIR] [BEESBOOK_DIR]
#
# Writes docs/report-beesbook.png (1280 px wide, the top of the page) and
# prints the report's size. Needs chromium and ../shared/data/beesbook.
set -eu
cd "$(dirname "$0")/.."
BUILD=${1:-build}
DATA=${2:-../shared/data/beesbook}
[ -f "$DATA/c0_2016_01.png" ] || { echo "report_screenshot: no BeesBook frames in $DATA" >&2; exit 1; }
command -v chromium >/dev/null || { echo "report_screenshot: chromium is not installed" >&2; exit 1; }
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
"$BUILD/combwatch" beesbook-scan "$DATA" --hive 2016 --seed 3 --out "$WORK/scan" >/dev/null
"$BUILD/combwatch" diagnose "$WORK/scan" --out "$WORK/diag" --quiet
"$BUILD/combwatch" map "$WORK/scan" --out "$WORK/map" --quiet
# The committed picture leaves the map's mosaic out: its pixels would be a
# copy of the BeesBook frames, which stay out of the repository. The page
# then draws the footprints on white (the report over a mosaic: the page
# tests, or this script without the next line).
rm "$WORK/map/preview.json"
"$BUILD/combwatch" report "$WORK/scan" "$WORK/diag" --map "$WORK/map" --out "$WORK/report" >/dev/null
chromium --headless --no-sandbox --disable-gpu --no-first-run --user-data-dir="$WORK/profile" \
  --virtual-time-budget=8000 --window-size=1280,1800 --screenshot="$PWD/docs/report-beesbook.png" \
  "file://$WORK/report/index.html" >/dev/null 2>&1
echo "docs/report-beesbook.png written; the report: $(du -sb "$WORK/report" | cut -f1) bytes" \
  "(index.html $(wc -c <"$WORK/report/index.html") bytes) for $(ls "$WORK/scan/frames" | wc -l) frames"
