#!/bin/sh
# The wrong-success sweep behind the acceptance guards (docs/diagnostics.md):
# diagnose + evaluate on sim small and dense, seeds 1-5, with and without the
# simulator's heatmaps, and on BeesBook scans at three tile sizes (26 runs). Each line
# ends with "accepted pairs more than 1.00 px wrong: N".
# usage: bench/safety_sweep.sh BUILD_DIR BEESBOOK_DIR [OUT_DIR]
set -eu
B="$1/combwatch"
DATA=$2
OUT=${3:-$(mktemp -d)}
mkdir -p "$OUT"
summary() { "$B" evaluate "$1" "$2" | sed -n '1p;3p' | tr '\n' ' '; echo; }
for seed in 1 2 3 4 5; do
  for preset in small dense; do
    d="$OUT/$preset$seed"
    rm -rf "$d"
    "$B" sim --preset "$preset" --seed "$seed" --out "$d/scan" --quiet
    for h in scan none; do
      "$B" diagnose "$d/scan" --out "$d/o$h" --heatmaps "$h" --quiet || true
      printf '%s seed=%s heatmaps=%s: ' "$preset" "$seed" "$h"
      summary "$d/scan" "$d/o$h"
    done
  done
done
for hive in 2016 2015; do
  for geometry in "800 450 5" "1200 675 9" "960 540 3"; do
    set -- $geometry
    d="$OUT/bb$hive-$1"
    rm -rf "$d"
    "$B" beesbook-scan "$DATA" --hive "$hive" --width "$1" --height "$2" --seed "$3" --out "$d/scan" > /dev/null
    "$B" diagnose "$d/scan" --out "$d/o" --quiet || true
    printf 'beesbook %s %sx%s: ' "$hive" "$1" "$2"
    summary "$d/scan" "$d/o"
  done
done
