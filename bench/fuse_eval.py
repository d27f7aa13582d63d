#!/usr/bin/env python3
# usage: bench/fuse_eval.py FUSE_DIR SCAN MAP OFFX OFFY [SCAN MAP OFFX OFFY]...  (offsets: the sims' --comb-offset-mm)
# fuse's to_first against the truth. Each map has its own gauge against its
# scan's truth (frame 0 fixed at odometry, the odometry's scale): G_m, the
# least-squares affine from truth frame centres to map frame centres. The
# comb is at truth world_m = truth world_0 + offset_m, so the true to_first
# is G_0 . T(-(off_m - off_0)) . G_m^-1; the error is the largest distance
# between the estimate and it at the corners of map m's extent.
import csv, json, sys, math
def poses(p):
    out = {}
    for r in csv.DictReader(open(p)):
        out[int(r['index'])] = [float(r[k]) for k in ('a','b','tx','c','d','ty')]
    return out
def apply(t, u, v): return (t[0]*u + t[1]*v + t[2], t[3]*u + t[4]*v + t[5])
def solve3(A, b):
    import copy
    M = [row[:] + [bb] for row, bb in zip(A, b)]
    for i in range(3):
        p = max(range(i, 3), key=lambda r: abs(M[r][i])); M[i], M[p] = M[p], M[i]
        for r in range(3):
            if r != i:
                f = M[r][i] / M[i][i]
                M[r] = [x - f*y for x, y in zip(M[r], M[i])]
    return [M[i][3] / M[i][i] for i in range(3)]
def fit_affine(src, dst):
    A = [[0]*3 for _ in range(3)]; bx = [0]*3; by = [0]*3
    for (x, y), (X, Y) in zip(src, dst):
        v = (x, y, 1)
        for i in range(3):
            for j in range(3): A[i][j] += v[i]*v[j]
            bx[i] += v[i]*X; by[i] += v[i]*Y
    px, py = solve3(A, bx), solve3(A, by)
    return [px[0], px[1], px[2], py[0], py[1], py[2]]
def inverse(t):
    det = t[0]*t[4] - t[1]*t[3]
    ia, ib, ic, id_ = t[4]/det, -t[1]/det, -t[3]/det, t[0]/det
    return [ia, ib, -(ia*t[2] + ib*t[5]), ic, id_, -(ic*t[2] + id_*t[5])]
def compose(p, q):  # p . q
    return [p[0]*q[0] + p[1]*q[3], p[0]*q[1] + p[1]*q[4], p[0]*q[2] + p[1]*q[5] + p[2],
            p[3]*q[0] + p[4]*q[3], p[3]*q[1] + p[4]*q[4], p[3]*q[2] + p[4]*q[5] + p[5]]
fuse = json.load(open(sys.argv[1] + '/fuse.json'))
args = sys.argv[2:]
groups = [args[i:i+4] for i in range(0, len(args), 4)]
def gauge(scan, mp):
    sj = json.load(open(scan + '/scan.json'))
    w, h = sj['image_size']
    tr, mo = poses(scan + '/truth.csv'), poses(mp + '/poses.csv')
    src, dst = [], []
    for k in mo:
        if k in tr:
            src.append(apply(tr[k], (w-1)/2, (h-1)/2)); dst.append(apply(mo[k], (w-1)/2, (h-1)/2))
    return fit_affine(src, dst), w, h, 1000.0 / sj['pixel_size_um'], mo
G0, _, _, _, _ = gauge(groups[0][0], groups[0][1])
off0 = (float(groups[0][2]), float(groups[0][3]))
worst = 0
for m, g in enumerate(groups):
    Gm, w, h, px, mo = gauge(g[0], g[1])
    off = ((float(g[2]) - off0[0]) * px, (float(g[3]) - off0[1]) * px)
    true = compose(G0, compose([1, 0, -off[0], 0, 1, -off[1]], inverse(Gm)))
    info = fuse['maps'][m]
    est = info['to_first']
    xs = [p[2] for p in mo.values()]; ys = [p[5] for p in mo.values()]
    err = 0
    for x in (min(xs), max(xs) + w):
        for y in (min(ys), max(ys) + h):
            e = apply(est, x, y); t = apply(true, x, y)
            err = max(err, math.hypot(e[0]-t[0], e[1]-t[1]))
    if m > 0 and info['registered']: worst = max(worst, err)
    print(f"map {m}: registered={info['registered']} true=({true[2]:.2f},{true[5]:.2f}) est=({est[2]:.2f},{est[5]:.2f}) "
          f"max_error_px={err:.3f} predicted_px={info['predicted_error_px']:.3f} grey_residual={info['residual_grey']:.1f}")
print(f"worst_error_px={worst:.3f}")
