#!/usr/bin/env python3
"""Writes the checked-in regression scans (tests/regression/scans/) with the
combwatch CLI. Run it only to change the scans themselves; the expectations
are regress.py's business.

  python3 tests/regression/make_scans.py --combwatch build/combwatch

  sim-can   `combwatch sim --preset small` (3 rows of 8, heatmaps) whose
            positions travel as CAN traffic only: can.log on id 0x123,
            big-endian 32-bit signals in 0.5 um steps, described by
            gantry.dbc; plus a foreign id and two error frames, which the
            reader must skip and count.
  damaged   a 2 x 4 sim scan, damaged as disks and cables damage them: a
            truncated PNG, a missing frame file, a frames.csv timestamp that
            goes backwards, a garbage positions.csv line.
"""
import argparse
import csv
import os
import shutil
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))

DBC = """VERSION ""

BU_: Gantry

BO_ 291 GantryPosition: 8 Gantry
 SG_ X : 7|32@0- (0.0005,0) [0|0] "mm" Vector__XXX
 SG_ Y : 39|32@0- (0.0005,0) [0|0] "mm" Vector__XXX
"""


def sim(combwatch, out, *args):
    subprocess.run([combwatch, "sim", "--out", out, "-q", "--threads", "2", *args], check=True)


def be32(v):
    return (v & 0xFFFFFFFF).to_bytes(4, "big").hex().upper()


def make_sim_can(combwatch, out):
    sim(combwatch, out, "--preset", "small", "--seed", "20", "--scan-id", "sim-can", "--robot", "regress", "--side", "A")
    lines = []
    with open(os.path.join(out, "positions.csv")) as f:
        rows = list(csv.DictReader(f))
    for k, r in enumerate(rows):
        t = int(r["timestamp_ns"])
        stamp = "(%d.%06d)" % (t // 1000000000, (t % 1000000000) // 1000)
        x = round(float(r["x_mm"]) / 0.0005)
        y = round(float(r["y_mm"]) / 0.0005)
        lines.append("%s can0 123#%s%s" % (stamp, be32(x), be32(y)))
        if k % 50 == 25:  # another node's traffic, ignored
            lines.append("%s can0 310#E8030000D0070000" % stamp)
        if k in (100, 300):  # error frames (CAN_ERR_FLAG | CAN_ERR_PROT), counted
            lines.append("%s can0 20000008#0000000000000000" % stamp)
    os.remove(os.path.join(out, "positions.csv"))
    with open(os.path.join(out, "can.log"), "w") as f:
        f.write("\n".join(lines) + "\n")
    with open(os.path.join(out, "gantry.dbc"), "w") as f:
        f.write(DBC)


def make_damaged(combwatch, out):
    sim(combwatch, out, "--preset", "small", "--rows", "2", "--cols", "4", "--seed", "21", "--no-heatmaps",
        "--scan-id", "damaged", "--robot", "regress", "--side", "B")
    frames = os.path.join(out, "frames")
    with open(os.path.join(frames, "frame_000002.png"), "r+b") as f:  # truncated mid-stream
        f.truncate(os.path.getsize(f.name) // 3)
    os.remove(os.path.join(frames, "frame_000005.png"))  # the file is gone, the line stays
    with open(os.path.join(out, "frames.csv")) as f:
        lines = f.read().splitlines()
    # frame 6 recorded with frame 4's timestamp: not increasing
    fields = lines[1 + 6].split(",")
    fields[1] = lines[1 + 4].split(",")[1]
    lines[1 + 6] = ",".join(fields)
    with open(os.path.join(out, "frames.csv"), "w") as f:
        f.write("\n".join(lines) + "\n")
    with open(os.path.join(out, "positions.csv")) as f:
        plines = f.read().splitlines()
    plines.insert(40, "17237160,not-a-number,")
    with open(os.path.join(out, "positions.csv"), "w") as f:
        f.write("\n".join(plines) + "\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--combwatch", default=os.path.join(HERE, "../../build/combwatch"))
    args = ap.parse_args()
    scans = os.path.join(HERE, "scans")
    for name, make in (("sim-can", make_sim_can), ("damaged", make_damaged)):
        out = os.path.join(scans, name)
        shutil.rmtree(out, ignore_errors=True)
        os.makedirs(scans, exist_ok=True)
        make(args.combwatch, out)
        size = sum(os.path.getsize(os.path.join(d, f)) for d, _, fs in os.walk(out) for f in fs)
        print("%s: %.2f MB" % (out, size / 1e6))
    return 0


if __name__ == "__main__":
    sys.exit(main())
