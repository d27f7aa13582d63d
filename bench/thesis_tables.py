#!/usr/bin/env python3
"""The thesis's mapping experiments on simulated scans, printed as tables
(issue 3, part 4). Every figure comes from `combwatch map` runs made here:

  Table 5.1  N_i (inter-row neighbours, 0..9) against the map consistency E,
             the mean inter-row E_grad under the optimised poses. E is taken
             over one fixed set of pairs for every N_i (the inter-row
             candidates of N_i = 2, `--consistency-neighbours 2`: each frame
             with its two nearest frames above and below), so the rows
             compare; N_i = 0 optimises with intra-row edges only.
  Table 5.2  bee weighting scheme (none, binary mask, distance transform)
             against inter-row success, and how many successes are wrong
             (more than 1 px off the truth at the centre of the pair's overlap).
  Table 5.3/5.4  success against occlusion (heatmap share of the overlap),
             intra- and inter-row pairs.

  bench/thesis_tables.py BUILD_DIR [OUT_DIR] [--presets drift,dense] [--seeds 1]

Scans are simulated into OUT_DIR once (a temporary directory by default) and
reused. Frames with bees come from the sim's heatmaps, so the weighting
schemes have the detector output they need.
"""
import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile


def run(cmd):
    r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # Exit 3: the scan had input defects (reported); the outputs are written.
    if r.returncode not in (0, 3):
        sys.exit("failed (%d): %s\n%s" % (r.returncode, " ".join(cmd), r.stderr))
    return r.stdout


def affine(row):
    return [[float(row["a"]), float(row["b"]), float(row["tx"])],
            [float(row["c"]), float(row["d"]), float(row["ty"])]]


def compose(p, q):  # p * q, 2x3 affines
    return [[p[r][0] * q[0][c] + p[r][1] * q[1][c] + (p[r][2] if c == 2 else 0) for c in range(3)] for r in range(2)]


def inverse(p):
    a, b, tx = p[0]
    c, d, ty = p[1]
    det = a * d - b * c
    ia, ib, ic, id_ = d / det, -b / det, -c / det, a / det
    return [[ia, ib, -(ia * tx + ib * ty)], [ic, id_, -(ic * tx + id_ * ty)]]


def apply(p, x, y):
    return p[0][0] * x + p[0][1] * y + p[0][2], p[1][0] * x + p[1][1] * y + p[1][2]


def pair_error_px(measured, truth, width, height):
    """Distance between measured and true T_ij at the centroid of the points
    of frame j that the true T_ij maps inside frame i (17 x 10 lattice): the
    translation a pair gives the pose graph (a thin inter-row strip gives it
    nothing else)."""
    xs, ys = [], []
    for gx in range(17):
        for gy in range(10):
            x, y = gx * (width - 1) / 16.0, gy * (height - 1) / 9.0
            tx, ty = apply(truth, x, y)
            if 0 <= tx <= width - 1 and 0 <= ty <= height - 1:
                xs.append(x)
                ys.append(y)
    if not xs:
        return float("inf")
    cx, cy = sum(xs) / len(xs), sum(ys) / len(ys)
    mx, my = apply(measured, cx, cy)
    tx, ty = apply(truth, cx, cy)
    return ((mx - tx) ** 2 + (my - ty) ** 2) ** 0.5


def load_scan_meta(scan):
    with open(os.path.join(scan, "scan.json")) as f:
        meta = json.load(f)
    truth = {}
    with open(os.path.join(scan, "truth.csv")) as f:
        for row in csv.DictReader(f):
            truth[int(row["index"])] = affine(row)
    width, height = meta["image_size"]
    return int(width), int(height), truth


def map_scan(binary, scan, out, *args):
    run([binary, "map", scan, "--out", out, "--no-mosaic", "-q", *args])
    with open(os.path.join(out, "report.json")) as f:
        report = json.load(f)
    with open(os.path.join(out, "edges.csv")) as f:
        edges = list(csv.DictReader(f))
    return report, edges


def table_ni(binary, scans, out):
    print("Table 5.1: N_i against the map consistency E (inter-row pairs of N_i = 2; lower is better)\n")
    print("| N_i | " + " | ".join(os.path.basename(s) for s in scans) + " | mean change vs odometry |")
    print("| --- | " + " | ".join("---" for _ in scans) + " | --- |")
    odometry = {}
    for ni in range(0, 10):
        cells, changes = [], []
        for s in scans:
            report, _ = map_scan(binary, s, os.path.join(out, "ni", os.path.basename(s), str(ni)),
                                 "--inter-neighbours", str(ni), "--consistency-neighbours", "2",
                                 "--consistency-level", "0")  # the thesis measured E at full resolution
            c = report["consistency"]
            odometry[s] = c["e_odometry"]
            cells.append("%.4f" % c["e_optimised"])
            changes.append((c["e_optimised"] - c["e_odometry"]) / c["e_odometry"])
        print("| %d | %s | %+.1f %% |" % (ni, " | ".join(cells), 100 * sum(changes) / len(changes)))
    print("| odometry | %s | |" % " | ".join("%.4f" % odometry[s] for s in scans))
    print()


def table_weights(binary, scans, out):
    print("Table 5.2: bee weighting against inter-row success (no bee-colony recovery)\n")
    print("| scan | weighting | inter-row success | wrong successes (> 1 px at the overlap's centre) | intra-row success |")
    print("| --- | --- | --- | --- | --- |")
    for s in scans:
        width, height, truth = load_scan_meta(s)
        for scheme, label in (("none", "none"), ("binary", "binary mask"), ("distance", "distance transform")):
            _, edges = map_scan(binary, s, os.path.join(out, "w", os.path.basename(s), scheme),
                                "--weights", scheme, "--no-recovery")
            stats = {}
            for kind in ("intra", "inter"):
                rows = [e for e in edges if e["kind"] == kind]
                ok = [e for e in rows if e["success"] == "1"]
                wrong = sum(1 for e in ok if pair_error_px(
                    affine(e), compose(inverse(truth[int(e["i"])]), truth[int(e["j"])]), width, height) > 1.0)
                stats[kind] = (len(ok), len(rows), wrong)
            si, sn = stats["inter"], stats["intra"]
            print("| %s | %s | %d / %d (%.1f %%) | %d | %d / %d (%.1f %%) |" % (
                os.path.basename(s), label, si[0], si[1], 100.0 * si[0] / max(si[1], 1), si[2],
                sn[0], sn[1], 100.0 * sn[0] / max(sn[1], 1)))
    print()


def table_occlusion(binary, scans, out):
    bins = [(0.0, 0.2), (0.2, 0.4), (0.4, 0.6), (0.6, 0.8), (0.8, 1.01)]
    counts = {kind: [[0, 0] for _ in bins] for kind in ("intra", "inter")}
    for s in scans:
        # The distance-transform weighting (the thesis's best) with recovery.
        _, edges = map_scan(binary, s, os.path.join(out, "w", os.path.basename(s), "occlusion"),
                            "--weights", "distance")
        for e in edges:
            occ = float(e["occlusion"]) if e["occlusion"] else 0.0
            for b, (lo, hi) in enumerate(bins):
                if lo <= occ < hi:
                    counts[e["kind"]][b][1] += 1
                    counts[e["kind"]][b][0] += e["success"] == "1"
    for number, kind in (("5.3", "intra"), ("5.4", "inter")):
        print("Table %s: %s-row success against occlusion (distance-transform weights, recovery on)\n" % (number, kind))
        print("| occlusion | pairs | success |")
        print("| --- | --- | --- |")
        for (lo, hi), (ok, n) in zip(bins, counts[kind]):
            print("| %d-%d %% | %d | %s |" % (100 * lo, min(100, 100 * hi), n,
                                            "%.1f %%" % (100.0 * ok / n) if n else "-"))
        print()


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("build")
    ap.add_argument("out", nargs="?")
    ap.add_argument("--presets", default="drift,dense")
    ap.add_argument("--seeds", default="1")
    ap.add_argument("--tables", default="ni,weights,occlusion")
    a = ap.parse_args()
    binary = os.path.join(a.build, "combwatch")
    out = a.out or tempfile.mkdtemp(prefix="combwatch-thesis-")
    os.makedirs(out, exist_ok=True)
    scans = []
    for preset in a.presets.split(","):
        for seed in a.seeds.split(","):
            scan = os.path.join(out, "%s-%s" % (preset, seed))
            if not os.path.isdir(scan):
                run([binary, "sim", "--preset", preset, "--seed", seed, "--out", scan, "-q"])
            scans.append(scan)
    tables = a.tables.split(",")
    if "ni" in tables:
        table_ni(binary, scans, out)
    if "weights" in tables:
        table_weights(binary, scans, out)
    if "occlusion" in tables:
        table_occlusion(binary, scans, out)
    print("scans and map outputs: %s" % out)


if __name__ == "__main__":
    main()
