#!/usr/bin/env python3
"""A 9000-frame scan for the report page benchmark (bench/report_page.sh),
without 9000 images: the scan folder (scan.json, frames.csv, positions.csv,
empty frame files, so that the scan loads), a diagnosis whose adjacent pairs
repeat those of a real (small) diagnosis, and a map folder with the
odometry as poses.csv and a 4096 px preview.png + preview.json.

    python3 bench/make_report_fixture.py SMALL_DIAGNOSTICS_JSON OUT [--rows 60 --cols 150]

Writes OUT/scan, OUT/diag/diagnostics.json and OUT/map.
"""
import argparse
import copy
import json
import math
import os
import struct
import zlib

W, H = 1920, 1080
STEP_X, STEP_Y = 0.25 * W, 0.8 * H  # 75 % overlap along a row, 20 % between rows
MM_TO_PX = 25.0


def write_png(path, width, height, rows):
    """8-bit greyscale PNG from an iterable of `height` rows of `width` bytes."""
    raw = b"".join(b"\0" + bytes(r) for r in rows)
    def chunk(kind, data):
        c = struct.pack(">I", len(data)) + kind + data
        return c + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n")
        f.write(chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)))
        f.write(chunk(b"IDAT", zlib.compress(raw, 6)))
        f.write(chunk(b"IEND", b""))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("diagnostics")
    ap.add_argument("out")
    ap.add_argument("--rows", type=int, default=60)
    ap.add_argument("--cols", type=int, default=150)
    a = ap.parse_args()
    src = json.load(open(a.diagnostics))
    scan, diag, mapdir = (os.path.join(a.out, d) for d in ("scan", "diag", "map"))
    for d in (os.path.join(scan, "frames"), diag, mapdir):
        os.makedirs(d, exist_ok=True)

    meta = {"format": "combwatch-scan/1", "scan_id": "report-bench", "robot": "sim", "side": "A",
            "pixel_size_um": 40.0, "image_size": [W, H],
            "odometry": {"mm_to_px": [[MM_TO_PX, 0.0], [0.0, MM_TO_PX]]}}
    json.dump(meta, open(os.path.join(scan, "scan.json"), "w"))
    t0 = 1723716000000000000
    frames, positions, poses = ["index,timestamp_ns,file"], ["timestamp_ns,x_mm,y_mm"], ["index,a,b,tx,c,d,ty"]
    k = 0
    for r in range(a.rows):
        for c in range(a.cols):
            cc = c if r % 2 == 0 else a.cols - 1 - c
            t = t0 + k * 250_000_000
            name = "f%06d.png" % k
            frames.append("%d,%d,%s" % (k, t, name))
            open(os.path.join(scan, "frames", name), "w").close()
            x, y = cc * STEP_X, r * STEP_Y
            positions.append("%d,%.4f,%.4f" % (t - 10_000_000, x / MM_TO_PX, y / MM_TO_PX))
            positions.append("%d,%.4f,%.4f" % (t + 10_000_000, x / MM_TO_PX, y / MM_TO_PX))
            poses.append("%d,1,0,%.3f,0,1,%.3f" % (k, x, y))
            k += 1
    open(os.path.join(scan, "frames.csv"), "w").write("\n".join(frames) + "\n")
    open(os.path.join(scan, "positions.csv"), "w").write("\n".join(positions) + "\n")
    open(os.path.join(mapdir, "poses.csv"), "w").write("\n".join(poses) + "\n")

    adjacent = [p for p in src["pairs"] if p["kind"] == "intra" and p["step"] == 1]
    pairs, n = [], 0
    for r in range(a.rows):
        for c in range(a.cols - 1):
            i = r * a.cols + c
            p = copy.deepcopy(adjacent[n % len(adjacent)])
            n += 1
            p["i"], p["j"], p["row"] = i, i + 1, r
            p["direction"] = "forward" if r % 2 == 0 else "reverse"
            pairs.append(p)
    out = copy.deepcopy(src)
    out["pairs"], out["scan_id"], out["issues"] = pairs, meta["scan_id"], []
    out["summary"]["frames"], out["summary"]["pairs"] = a.rows * a.cols, len(pairs)
    json.dump(out, open(os.path.join(diag, "diagnostics.json"), "w"))

    # A comb-like preview (rings of cells with noise), 4096 px wide as the
    # mosaic writes it, placed over the canvas of the footprints.
    cw, ch = (a.cols - 1) * STEP_X + W, (a.rows - 1) * STEP_Y + H
    pw = 4096
    ph = round(ch * pw / cw)
    seed = 12345
    cx = [math.cos(x * 0.21) for x in range(pw)]
    def rows():
        nonlocal seed
        for y in range(ph):
            cy = 50 * math.cos(y * 0.21)
            row = bytearray(pw)
            for x in range(pw):
                seed = (seed * 1103515245 + 12345) & 0x7FFFFFFF
                row[x] = int(110 + cy * cx[x]) + (seed >> 26)  # 60..222
            yield row
    write_png(os.path.join(mapdir, "preview.png"), pw, ph, rows())
    fx, fy = cw / pw, ch / ph
    json.dump({"format": "combwatch-preview/1", "layer": "mosaic", "width": pw, "height": ph,
               "origin": [-0.5 + 0.5 * fx, -0.5 + 0.5 * fy], "pixel_size": [fx, fy]},
              open(os.path.join(mapdir, "preview.json"), "w"))
    print("%d frames, %d adjacent pairs (%d failed), preview %dx%d" %
          (a.rows * a.cols, len(pairs), sum(not p["success"] for p in pairs), pw, ph))


if __name__ == "__main__":
    main()
