#!/bin/sh
# The 3D registration benchmark table: abc, ga, icp (ours) and PCL's ICP
# (when built with PCL) from the same random predicted motions, on the bunny
# and the stereo table scene fetched into the build tree at configure time.
#   bench/register3d/run.sh BUILD_DIR [STARTS]
set -eu
build=${1:?usage: run.sh BUILD_DIR [STARTS]}
starts=${2:-50}
data="$build/testdata/pcl"
for f in bun0.pcd table_scene_mug_stereo_textured.pcd; do
  [ -f "$data/$f" ] || { echo "run.sh: $data/$f missing (configure with network to fetch python3-pcl)" >&2; exit 1; }
done
cmake --build "$build" --target register3d_bench >/dev/null
exec "$build/bench/register3d/register3d_bench" --starts "$starts" \
  --case "bunny=$data/bun0.pcd" --case "table=$data/table_scene_mug_stereo_textured.pcd"
