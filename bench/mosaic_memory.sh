#!/bin/sh
# Peak memory (RSS) and time of the Deep Zoom mosaic on a hive-sized pose set:
# a 20 x 450 serpentine of 1920x1080 frames (the `hive` preset's 9000-frame
# layout, steps of 48 px along a row and 864 px between rows), the frames of a
# 16-frame sim hive scan reused under those poses. The figure to hold: well
# within 2 GB however many frames, because memory is bounded by the band.
#
# usage: bench/mosaic_memory.sh BUILD_DIR [GRID] [WORK_DIR]
#   GRID defaults to 20x450; WORK_DIR to a fresh mktemp folder (removed after).
set -eu
BUILD=${1:?usage: bench/mosaic_memory.sh BUILD_DIR [GRID] [WORK_DIR]}
GRID=${2:-20x450}
WORK=${3:-}
if [ -z "$WORK" ]; then
  WORK=$(mktemp -d)
  trap 'rm -rf "$WORK"' EXIT
fi
"$BUILD/combwatch" sim --preset hive --rows 1 --cols 16 --quiet --out "$WORK/scan"
/usr/bin/time -v "$BUILD/combwatch" bench-mosaic "$WORK/scan" --grid "$GRID" --step-x 48 --step-y 864 \
  --quiet --out "$WORK/map" 2>"$WORK/time.txt"
grep -E "Maximum resident set size|Elapsed \(wall clock\)|User time|System time" "$WORK/time.txt"
du -sh "$WORK/map/mosaic_files" | sed 's/^/tiles on disk: /'
