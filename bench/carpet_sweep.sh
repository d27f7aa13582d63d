#!/bin/sh
# The bee-carpet sweep of issue 15 (docs/diagnostics.md): diagnose + evaluate on
# scans cut from the BeesBook 2015 (carpet) and 2016 (moderate) frames at four
# tile sizes, three steps and three odometry noise levels, plus odometry faults
# (2.5 % scale error, backlash, jumps), and sim `dense` and `small` at 5 seeds
# with and without heatmaps (small: the camera's own affine jitter). One line per scan: adjacent pairs, right (within 1 px,
# accepted or not), accepted-right, accepted-wrong, median error of the
# accepted pairs; then the totals and the 95 % upper bound on the rate of
# wrong successes (Clopper-Pearson, one-sided). OUT_DIR/runs/N keeps each scan's
# truth.csv, scan.json and diagnostics.json.
# usage: bench/carpet_sweep.sh BUILD_DIR BEESBOOK_DIR [OUT_DIR] [-- diagnose options...]
# QUICK=1 runs one step and one noise level per size (a fifth of the scans).
set -eu
B="$1/combwatch"
DATA=$2
shift 2
OUT=$(mktemp -d)
if [ $# -gt 0 ] && [ "$1" != "--" ]; then OUT=$1; shift; fi
if [ $# -gt 0 ] && [ "$1" = "--" ]; then shift; fi
mkdir -p "$OUT"
: > "$OUT/pairs.tsv"
runs=0

# One scan: diagnose with the extra options, evaluate, append its pairs, print its line.
run() {
  name=$1 scan=$2
  shift 2
  runs=$((runs + 1))
  keep="$OUT/runs/$runs"
  mkdir -p "$keep"
  "$B" diagnose "$scan" --out "$OUT/o" --quiet "$@" > /dev/null 2>&1 || true
  # What the pairs can be re-judged from offline: the truth, the meta, the diagnosis.
  cp "$scan/truth.csv" "$scan/scan.json" "$OUT/o/diagnostics.json" "$keep/" 2>/dev/null || true
  echo "$name" > "$keep/name"
  "$B" evaluate "$scan" "$OUT/o" --pairs | awk -F'\t' -v name="$name" '
    $1 ~ /^[0-9]+$/ && $3 == 1 {
      n++; if ($6 <= 1) r++
      if ($5 == 1) { if ($6 <= 1) ar++; else aw++; e[++m] = $6 }
      print name "\t" $0 >> "'"$OUT/pairs.tsv"'"
    }
    END {
      # median of the accepted errors (insertion sort: small arrays)
      for (i = 2; i <= m; i++) { v = e[i]; j = i - 1; while (j > 0 && e[j] > v) { e[j + 1] = e[j]; j-- } e[j + 1] = v }
      med = m ? (m % 2 ? e[(m + 1) / 2] : (e[m / 2] + e[m / 2 + 1]) / 2) : -1
      printf "%-44s pairs %4d right %5.1f%% accepted-right %5.1f%% accepted-wrong %d median %.3f\n",
             name, n, n ? 100 * r / n : 0, n ? 100 * ar / n : 0, aw, med
    }'
  rm -rf "$OUT/o"
}

scan="$OUT/scan"
for hive in 2015 2016; do
  for size in 640x360 800x450 960x540 1200x675; do
    w=${size%x*} h=${size#*x}
    steps="0.2 0.27 0.35" noises="0.5 2 5"
    if [ "${QUICK:-0}" = 1 ]; then steps=0.27 noises=5; fi
    for step in $steps; do
      for noise in $noises; do
        rm -rf "$scan"
        "$B" beesbook-scan "$DATA" --hive "$hive" --width "$w" --height "$h" --step-x "$step" --noise-px "$noise" \
          --seed "$w" --out "$scan" > /dev/null
        run "bb$hive $size step $step noise $noise" "$scan" "$@"
      done
    done
    for fault in "--scale-error 0.025" "--backlash-px 8" "--jump-px 6 --jump-every 5"; do
      rm -rf "$scan"
      # shellcheck disable=SC2086
      "$B" beesbook-scan "$DATA" --hive "$hive" --width "$w" --height "$h" --noise-px 2 $fault --seed "$h" \
        --out "$scan" > /dev/null
      run "bb$hive $size $fault" "$scan" "$@"
    done
  done
done
for seed in 1 2 3 4 5; do
  for preset in dense small; do
    rm -rf "$scan"
    "$B" sim --preset "$preset" --seed "$seed" --out "$scan" --quiet
    for heat in scan none; do run "sim $preset seed $seed heatmaps $heat" "$scan" --heatmaps "$heat" "$@"; done
  done
done
rm -rf "$scan"

awk -F'\t' '{ n++; if ($7 <= 1) r++; if ($6 == 1) { if ($7 <= 1) ar++; else aw++ } }
  END {
    # One-sided 95 % Clopper-Pearson upper bound on the wrong-success rate
    # over the accepted pairs, by bisection on the binomial tail.
    a = ar + aw; lo = 0; hi = 1
    for (it = 0; it < 60; it++) {
      p = (lo + hi) / 2; tail = 0; term = (1 - p) ^ a
      for (k = 0; k <= aw; k++) { tail += term; term *= (a - k) / (k + 1) * p / (1 - p) }
      if (tail > 0.05) lo = p; else hi = p
    }
    printf "total: pairs %d, right %d (%.1f%%), accepted-right %d (%.1f%%), accepted-wrong %d; ", n, r, 100 * r / n, ar, 100 * ar / n, aw
    printf "wrong-success rate 95%% upper bound %.3f%% of %d accepted\n", 100 * hi, a
  }' "$OUT/pairs.tsv"
echo "per-pair evidence: $OUT/pairs.tsv"
