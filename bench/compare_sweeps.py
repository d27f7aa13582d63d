#!/usr/bin/env python3
"""Compares two runs of bench/carpet_sweep.sh pair by pair (a before/after of
one change): per set of scans, the pairs accepted before and after, in both,
the wrong successes (accepted and more than 1 px off) and the median error of
the accepted pairs.

  bench/compare_sweeps.py BEFORE/pairs.tsv AFTER/pairs.tsv
"""
import statistics
import sys


def load(path):
    runs = {}
    with open(path) as f:
        for line in f:
            fields = line.rstrip("\n").split("\t")
            # name, i, j, step, row, accepted, error_px, ... (combwatch evaluate --pairs)
            runs.setdefault((fields[0], fields[1]), []).append((int(fields[5]), float(fields[6])))
    return runs


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    before, after = load(sys.argv[1]), load(sys.argv[2])
    sets = {}
    for key, pairs in before.items():
        words = key[0].split()
        name = " ".join(words[:2])  # "bb2016 640x360", "sim dense"
        s = sets.setdefault(name, {"n": 0, "a0": 0, "a1": 0, "both": 0, "w0": 0, "w1": 0, "e0": [], "e1": []})
        for (acc0, e0), (acc1, e1) in zip(pairs, after.get(key, [])):
            s["n"] += 1
            s["a0"] += acc0
            s["a1"] += acc1
            s["both"] += acc0 and acc1
            s["w0"] += acc0 and e0 > 1
            s["w1"] += acc1 and e1 > 1
            if acc0:
                s["e0"].append(e0)
            if acc1:
                s["e1"].append(e1)
    median = lambda v: "%.4f" % statistics.median(v) if v else "-"
    print("| set | pairs | accepted before | after | in both | wrong before / after | median error before | after |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    total = {"n": 0, "a0": 0, "a1": 0, "both": 0, "w0": 0, "w1": 0, "e0": [], "e1": []}
    for name, s in sorted(sets.items()):
        for k in total:
            total[k] += s[k]
        print("| %s | %d | %d | %d | %d | %d / %d | %s | %s |" % (name, s["n"], s["a0"], s["a1"], s["both"], s["w0"],
                                                               s["w1"], median(s["e0"]), median(s["e1"])))
    t = total
    print("| all | %d | %d | %d | %d | %d / %d | %s | %s |" % (t["n"], t["a0"], t["a1"], t["both"], t["w0"], t["w1"],
                                                           median(t["e0"]), median(t["e1"])))


if __name__ == "__main__":
    main()
