#!/bin/sh
# Intra-row success and wrong successes per bee-weighting scheme, on simulated
# scans (with heatmaps) and on scans cut from the real BeesBook frames (no
# heatmaps exist there, so only the model-free scheme and none apply).
# usage: bench/weighting_table.sh BUILD_DIR [BEESBOOK_DIR] [OUT_DIR]
set -eu
B="$1/combwatch"
DATA=${2:-}
OUT=${3:-$(mktemp -d)}
mkdir -p "$OUT"

row() {  # scan label diagnose-options...
  scan=$1; label=$2; shift 2
  "$B" diagnose "$scan" --out "$OUT/d" --quiet "$@" || true
  "$B" evaluate "$scan" "$OUT/d" > "$OUT/e.txt"
  acc=$(sed -n 1p "$OUT/e.txt" | sed 's/.*accepted \([0-9]*\) (\([0-9.]*%\)).*/\1 \2/')
  wrong=$(sed -n 3p "$OUT/e.txt" | sed 's/.*wrong: //')
  med=$(sed -n 2p "$OUT/e.txt" | sed 's/.*median \([0-9.]*\).*/\1/')
  printf '%-22s %-26s accepted %-12s wrong %-3s median error %s px\n' "$(basename "$scan")" "$label" "$acc" "$wrong" "$med"
}

for preset in small dense; do
  for seed in 1 2; do
    scan="$OUT/$preset-$seed"
    [ -d "$scan" ] || "$B" sim --preset "$preset" --seed "$seed" --out "$scan" --quiet
    row "$scan" "none"              --heatmaps none --no-robust
    row "$scan" "binary mask"       --heatmaps scan --weights binary --no-robust
    row "$scan" "distance transform" --heatmaps scan --weights distance --no-robust
    row "$scan" "model-free"        --heatmaps none
    row "$scan" "distance + model-free" --heatmaps scan --weights distance
  done
done
if [ -n "$DATA" ]; then
  for hive in 2016 2015; do
    scan="$OUT/beesbook-$hive"
    [ -d "$scan" ] || "$B" beesbook-scan "$DATA" --hive "$hive" --out "$scan" > /dev/null
    row "$scan" "none"       --heatmaps none --no-robust
    row "$scan" "model-free" --heatmaps none
  done
fi
