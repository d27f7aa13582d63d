#!/bin/sh
# The clear-comb figures of issue 17 (docs/mosaic.md) on the sim `hive`
# layout (1920x1080 frames at 20 um, overlap 0.975 within a row, 0.2 between
# rows), ROWS x COLS frames of it:
#  - one scan (seed 1) under its truth poses: plain, seamless and bee-free
#    layers; the share of covered pixels that show a bee (the heat of the view
#    each layer chose: the simulator's heatmaps are its true bee masks), PSNR
#    against the seamless layer of the same scan rendered without bees, and
#    seam visibility;
#  - SCANS scans of the same comb (--comb-seed 1, seeds 1..SCANS: other bees,
#    lighting and odometry errors; the comb offset by up to 1.5 mm against
#    the gantry's zero): `combwatch fuse` of the first 2, 3 and SCANS under
#    their truth poses (the composite's own figures, free of map error);
#  - the same scans mapped (`combwatch map`) and fused: to_first against the
#    truth (bench/fuse_eval.py), the figure fuse is judged on.
# usage: bench/clear_comb.sh BUILD_DIR [OUT_DIR] [ROWS] [COLS] [SCANS]
# PRESET (default hive) and COMB_SEED (default 1) choose another layout and comb.
# shellcheck disable=SC2086  # $off, $maps and $args are word lists on purpose
set -eu
BUILD=$1
B="$BUILD/combwatch"
M="$BUILD/bench/mosaic_metrics"
OUT=${2:-$(mktemp -d)}
ROWS=${3:-3}
COLS=${4:-40}
SCANS=${5:-5}
PRESET=${PRESET:-hive}
COMB_SEED=${COMB_SEED:-1}
HERE=$(dirname "$0")
mkdir -p "$OUT"
offsets="0 0|1.2 -0.7|-1.5 0.9|0.6 1.4|-0.9 -1.1"
sims() {
  s=1
  while [ "$s" -le "$SCANS" ]; do
    off=$(echo "$offsets" | cut -d'|' -f"$s")
    [ -d "$OUT/s$s" ] || "$B" sim --preset "$PRESET" --rows "$ROWS" --cols "$COLS" --comb-seed "$COMB_SEED" --seed "$s" \
      --comb-offset-mm $off --out "$OUT/s$s" -q
    s=$((s + 1))
  done
  [ -d "$OUT/ref" ] || "$B" sim --preset "$PRESET" --rows "$ROWS" --cols "$COLS" --comb-seed "$COMB_SEED" --seed 1 --coverage 0 \
    --out "$OUT/ref" -q
}
sims
t0=$(date +%s)
"$B" mosaic "$OUT/ref" --poses "$OUT/ref/truth.csv" --layer seamless --png "$OUT/ref.png" -q
echo "# $PRESET, comb seed $COMB_SEED: one scan, $ROWS x $COLS frames, truth poses"
for layer in plain seamless beefree; do
  heat=plain-heat
  [ "$layer" = plain ] || heat=beefree-heat
  [ "$layer" = seamless ] && heat=plain-heat  # seamless draws what plain draws
  "$B" mosaic "$OUT/s1" --poses "$OUT/s1/truth.csv" --layer "$layer" --png "$OUT/$layer.png" -q
  "$B" mosaic "$OUT/s1" --poses "$OUT/s1/truth.csv" --layer "$heat" --png "$OUT/$layer-heat.png" -q
  echo "$layer $("$M" --png "$OUT/$layer.png" --heat "$OUT/$layer-heat.png" --reference "$OUT/ref.png" \
    --scan "$OUT/s1" --poses "$OUT/s1/truth.csv" | cut -d' ' -f2-)"
done
echo "reference (no bees) $("$M" --png "$OUT/ref.png" --scan "$OUT/ref" --poses "$OUT/ref/truth.csv" | cut -d' ' -f2-)"

# Truth poses as maps: a map folder is poses.csv + report.json naming the scan.
s=1
while [ "$s" -le "$SCANS" ]; do
  mkdir -p "$OUT/t$s"
  cp "$OUT/s$s/truth.csv" "$OUT/t$s/poses.csv"
  printf '{"scan_dir": "%s"}\n' "$OUT/s$s" > "$OUT/t$s/report.json"
  s=$((s + 1))
done
echo "# fused, truth poses"
for n in 2 3 $SCANS; do
  maps=""
  s=1
  while [ "$s" -le "$n" ]; do maps="$maps $OUT/t$s"; s=$((s + 1)); done
  # Exit 3: a map did not register (named on stderr) and was left out; the rest is fused.
  "$B" fuse $maps --png "$OUT/fused$n.png" -q || [ $? -eq 3 ]
  "$B" fuse $maps --png "$OUT/fused$n-heat.png" --layer fused-heat -q 2> /dev/null || [ $? -eq 3 ]
  echo "fused $n $("$M" --png "$OUT/fused$n.png" --heat "$OUT/fused$n-heat.png" --reference "$OUT/ref.png" | cut -d' ' -f2-)"
done
t1=$(date +%s)
echo "# mapped and fused"
maps=""
args=""
s=1
while [ "$s" -le "$SCANS" ]; do
  [ -f "$OUT/m$s/poses.csv" ] || "$B" map "$OUT/s$s" --out "$OUT/m$s" --no-mosaic -q > /dev/null
  maps="$maps $OUT/m$s"
  args="$args $OUT/s$s $OUT/m$s $(echo "$offsets" | cut -d'|' -f"$s")"
  s=$((s + 1))
done
"$B" fuse $maps --out "$OUT/fused" -q || [ $? -eq 3 ]
python3 "$HERE/fuse_eval.py" "$OUT/fused" $args
echo "# composite and fuse wall time (truth-pose part): $((t1 - t0)) s"
