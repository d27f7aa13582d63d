#!/usr/bin/env python3
"""Lays a recorded scan out N times into one long scan, for the daemon's
memory and latency measurements (a 9000-frame 1920x1080 scan renders in ~35
CPU-minutes; this takes seconds). Frames and heatmaps are hard links; each
copy is shifted in time by the scan's span and in y by three row steps, so
every copy adds its own rows.

  combwatch sim --preset hive --rows 2 --cols 60 --out HIVE120
  bench/make_long_scan.py HIVE120 OUT 75        # 9000 frames
  /usr/bin/time -v build/combwatchd --replay OUT --state-dir S --no-mapping --exit-after-replay
"""
import json
import os
import sys


def main():
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    src, dst, copies = sys.argv[1], sys.argv[2], int(sys.argv[3])
    os.makedirs(os.path.join(dst, "frames"))
    os.makedirs(os.path.join(dst, "heatmaps"))
    with open(os.path.join(src, "frames.csv")) as f:
        frames = [line.strip().split(",") for line in f.readlines()[1:] if line.strip()]
    with open(os.path.join(src, "positions.csv")) as f:
        positions = [line.strip().split(",") for line in f.readlines()[1:] if line.strip()]
    span = int(positions[-1][0]) - int(positions[0][0]) + 20_000_000
    y_span = max(float(p[2]) for p in positions) - min(float(p[2]) for p in positions)
    y_shift = 3 * y_span if y_span > 0 else 100.0
    with open(os.path.join(src, "scan.json")) as f:
        meta = json.load(f)
    meta["scan_id"] = os.path.basename(os.path.normpath(dst))
    with open(os.path.join(dst, "scan.json"), "w") as f:
        json.dump(meta, f, indent=2)
    k = 0
    with open(os.path.join(dst, "frames.csv"), "w") as fo, open(os.path.join(dst, "positions.csv"), "w") as po:
        fo.write("index,timestamp_ns,file\n")
        po.write("timestamp_ns,x_mm,y_mm\n")
        for c in range(copies):
            for _, t, name in frames:
                new = "frame_%06d.png" % k
                os.link(os.path.join(src, "frames", name), os.path.join(dst, "frames", new))
                heat = os.path.join(src, "heatmaps", name)
                if os.path.exists(heat):
                    os.link(heat, os.path.join(dst, "heatmaps", new))
                fo.write("%d,%d,%s\n" % (k, int(t) + c * span, new))
                k += 1
            for t, x, y in positions:
                po.write("%d,%s,%.6f\n" % (int(t) + c * span, x, float(y) + c * y_shift))
    print("wrote %s: %d frames" % (dst, k))


if __name__ == "__main__":
    main()
