#!/bin/sh
# The 3D registration benchmarks.
#   bench/register3d/run.sh BUILD_DIR [STARTS]          abc, ga, icp (ours) and PCL's ICP (when built
#                                                       with PCL) from STARTS random predictions on the
#                                                       bun0 and stereo table cuts
#   bench/register3d/run.sh BUILD_DIR corpus [OPTION...]
#       the real-scan corpus: $CASES cuts (default 6) of every scan in ../shared/data/scans3d and of
#       python3-pcl's, one prediction each, every run with its evidence also in
#       BUILD_DIR/register3d-corpus.tsv; OPTIONs go to register3d_bench (--methods abc,ga, --rectify none, ...)
set -eu
build=${1:?usage: run.sh BUILD_DIR [STARTS | corpus [OPTION...]]}
data="$build/testdata/pcl"
for f in bun0.pcd table_scene_mug_stereo_textured.pcd; do
  [ -f "$data/$f" ] || { echo "run.sh: $data/$f missing (configure with network to fetch python3-pcl)" >&2; exit 1; }
done
cmake --build "$build" --target register3d_bench >/dev/null
bench="$build/bench/register3d/register3d_bench"
if [ "${2:-}" != corpus ]; then
  exec "$bench" --starts "${2:-50}" \
    --case "bunny=$data/bun0.pcd" --case "table=$data/table_scene_mug_stereo_textured.pcd"
fi
shared="$(cd "$(dirname "$0")/../../.." && pwd)/shared/data/scans3d"
[ -d "$shared" ] || { echo "run.sh: $shared missing: the corpus needs ../shared" >&2; exit 1; }
for f in table_scene_lms400.pcd milk_cartoon_all_small_clorox.pcd; do
  [ -f "$data/$f" ] || { echo "run.sh: $data/$f missing (reconfigure with network: rm $data/*.pcd; cmake $build)" >&2; exit 1; }
done
shift 2  # BUILD_DIR corpus
# The verdict is told the corpus's prediction error (its cuts' predictions
# are up to 12 degrees and 5% of the scan's extent off), as a robot states
# its odometry's; PREDICTION_ERROR="" leaves it unstated.
pe=${PREDICTION_ERROR-12,0.05}
exec "$bench" --cases "${CASES:-6}" --threads "$(nproc)" --tsv "$build/register3d-corpus.tsv" ${pe:+--prediction-error "$pe"} "$@" \
  --scan "kinect-room-3:kinect=$shared/capture0003.pcd" \
  --scan "kinect-room-5:kinect=$shared/capture0005.pcd" \
  --scan "kinect-tabletop:kinect=$data/milk_cartoon_all_small_clorox.pcd" \
  --scan "laser-room:laser=$shared/room_scan2.pcd" \
  --scan "laser-table:laser=$data/table_scene_lms400.pcd" \
  --scan "rgbd-fragment:rgbd=$shared/cloud_bin_1.pcd" \
  --scan "bunny045:triangulation=$shared/bun045.ply" \
  --scan "bun0:pcl-surface=$data/bun0.pcd" \
  --scan "stereo-table:stereo=$data/table_scene_mug_stereo_textured.pcd"
