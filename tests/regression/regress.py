#!/usr/bin/env python3
"""The regression scans: each case's `combwatch diagnose` and `combwatch map`
outputs against the expectations checked in under tests/regression/expected/.

  python3 tests/regression/regress.py                  # check every case (ctest runs one per case)
  python3 tests/regression/regress.py --case sim-can   # one case
  python3 tests/regression/regress.py --update         # regenerate the expectations, print what changed

Cases (README.md): sim-can and damaged are recorded scans checked in under
scans/; beesbook-2016 and beesbook-2015 are cut at run time from
../shared/data/beesbook (its frames may not be copied into this repository)
and skip (exit 77) without it.

Compared: every field of diagnostics.json, of the map's report.json, and every
cell of poses.csv and edges.csv.
  - Strings, booleans, integers and list lengths exactly: which pairs are
    accepted, why the others are not, every count.
  - Real numbers within 5e-3 absolute plus 1e-4 relative (a pose translation
    of 160 px within 0.021 px), iteration counts
    within 2 or 15 %, whichever is more. The same sources built at -O1 (the sanitizer build) and -O3
    round differently: a KLT then stops one iteration earlier or later, within
    its convergence tolerance (measured: 1.6e-4 on an affine element, 1e-3 px
    on a residual, 1.1e-3 um on a two-pair spread).
  - A pair that failed in both runs is compared by its flags and its failure
    reason only: the numbers of an estimate that diverged mean nothing.
  - Left out: wall times (keys with "seconds") and the thread count.
"""
import argparse
import csv
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, "../.."))
ABS_TOL = 5e-3
REL_TOL = 1e-4
ITERATION_TOL = 2
# ... or this share of the expected count, whichever is more: translation
# first (a translation stage, then the affine one) puts more refresh points
# on the way, and an inter-row edge with a 200-iteration budget took 23
# iterations at -O1 against 26 at -O3.
ITERATION_REL = 0.15
SKIP = 77


def beesbook_dir():
    for d in (os.environ.get("COMBWATCH_SHARED"), os.path.join(ROOT, "../shared")):
        if d and os.path.isfile(os.path.join(d, "data/beesbook/c0_2016_01.png")):
            return os.path.join(d, "data/beesbook")
    return None


# name -> (how to get the scan, diagnose arguments, map arguments)
CASES = {
    "sim-can": {"scan": "scans/sim-can", "diagnose": [], "map": []},
    "damaged": {"scan": "scans/damaged", "diagnose": [], "map": []},
    "beesbook-2016": {"beesbook": ["--hive", "2016", "--width", "640", "--height", "360", "--seed", "5"],
                      "diagnose": [], "map": []},
    "beesbook-2015": {"beesbook": ["--hive", "2015", "--width", "640", "--height", "360", "--seed", "5"],
                      "diagnose": [], "map": []},
}


def ignored(key):
    return "seconds" in key or key == "threads"


def is_number(s):
    try:
        float(s)
        return True
    except ValueError:
        return False


def close(a, b):
    return abs(a - b) <= ABS_TOL + REL_TOL * abs(b)


def failed_in_both(got, want):
    return isinstance(got, dict) and got.get("success") is False and want.get("success") is False


def compare(got, want, where, diffs):
    """Appends 'where: got X, expected Y' for every difference."""
    if isinstance(want, dict):
        if not isinstance(got, dict):
            diffs.append("%s: got %r, expected an object" % (where, got))
            return
        skip_numbers = failed_in_both(got, want)
        for k in sorted(set(want) | set(got)):
            if ignored(k):
                continue
            if skip_numbers and k not in ("i", "j", "kind", "success", "failure", "row", "step", "direction"):
                continue
            if k == "iterations" and isinstance(got.get(k), int) and isinstance(want.get(k), int):
                if abs(got[k] - want[k]) > max(ITERATION_TOL, ITERATION_REL * want[k]):
                    diffs.append("%s.%s: got %d, expected %d" % (where, k, got[k], want[k]))
                continue
            if k not in got:
                diffs.append("%s.%s: missing" % (where, k))
            elif k not in want:
                diffs.append("%s.%s: new field (%r)" % (where, k, got[k]))
            else:
                compare(got[k], want[k], "%s.%s" % (where, k), diffs)
    elif isinstance(want, list):
        if not isinstance(got, list) or len(got) != len(want):
            diffs.append("%s: got %s items, expected %d" % (where, len(got) if isinstance(got, list) else "no", len(want)))
            return
        for i, (g, w) in enumerate(zip(got, want)):
            compare(g, w, "%s[%d]" % (where, i), diffs)
    elif isinstance(want, bool) or isinstance(got, bool) or want is None or isinstance(want, str):
        if got != want:
            diffs.append("%s: got %r, expected %r" % (where, got, want))
    elif isinstance(want, int) and isinstance(got, int):
        if got != want:
            diffs.append("%s: got %d, expected %d" % (where, got, want))
    elif isinstance(want, (int, float)) and isinstance(got, (int, float)):
        if not (math.isfinite(got) == math.isfinite(want) and (not math.isfinite(want) or close(got, want))):
            diffs.append("%s: got %.9g, expected %.9g" % (where, got, want))
    else:
        diffs.append("%s: got %r, expected %r" % (where, got, want))




def run(cmd, log):
    r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    log.append("$ " + " ".join(cmd) + "\n" + r.stdout)
    return r.returncode


def produce(name, case, combwatch, work):
    """Runs the case; returns {relative file: parsed content} or an int exit code."""
    log = []
    if "beesbook" in case:
        data = beesbook_dir()
        if not data:
            print("%s: skipped, ../shared/data/beesbook is absent" % name)
            return SKIP
        scan = os.path.join(work, "scan")
        if run([combwatch, "beesbook-scan", data, "--out", scan] + case["beesbook"], log) != 0:
            print("".join(log))
            return 1
    else:
        scan = os.path.join(HERE, case["scan"])
    diag, mp = os.path.join(work, "diagnose"), os.path.join(work, "map")
    # A damaged scan exits non-zero (it has issues) and still writes its outputs.
    run([combwatch, "diagnose", scan, "--out", diag, "-q", "--threads", "2"] + case["diagnose"], log)
    run([combwatch, "map", scan, "--out", mp, "-q", "--threads", "2", "--no-mosaic"] + case["map"], log)
    out = {}
    for rel, kind in (("diagnostics.json", "json"), ("map/report.json", "json"), ("map/poses.csv", "csv"),
                      ("map/edges.csv", "csv")):
        path = os.path.join(diag if rel == "diagnostics.json" else mp, os.path.basename(rel))
        if not os.path.isfile(path):
            print("%s: %s was not written\n%s" % (name, rel, "".join(log)))
            return 1
        with open(path) as f:
            text = f.read().replace(os.path.realpath(scan), "<scan>").replace(scan, "<scan>")
        out[rel] = json.loads(text) if kind == "json" else text
    return out


def compare_csv(got_rows, want_rows, where, diffs):
    """Row by row under the header's names, with the rules of compare()."""
    if not got_rows or not want_rows or got_rows[0] != want_rows[0]:
        diffs.append("%s: header %r, expected %r" % (where, got_rows[:1], want_rows[:1]))
        return
    header = want_rows[0]
    if len(got_rows) != len(want_rows):
        diffs.append("%s: got %d rows, expected %d" % (where, len(got_rows) - 1, len(want_rows) - 1))
        return
    def record(row):
        out = {}
        for name, cell in zip(header, row):
            if name == "success":
                out[name] = cell == "1"
            elif cell.lstrip("-").isdigit():
                out[name] = int(cell)
            elif is_number(cell):
                out[name] = float(cell)
            else:
                out[name] = cell
        return out
    for k in range(1, len(want_rows)):
        compare(record(got_rows[k]), record(want_rows[k]), "%s[%d]" % (where, k), diffs)


def strip(j):
    if isinstance(j, dict):
        return {k: strip(v) for k, v in j.items() if not ignored(k)}
    if isinstance(j, list):
        return [strip(v) for v in j]
    return j


def check_case(name, combwatch, update):
    case = CASES[name]
    expected_dir = os.path.join(HERE, "expected", name)
    work = tempfile.mkdtemp(prefix="regress-%s-" % name)
    try:
        got = produce(name, case, combwatch, work)
        if isinstance(got, int):
            return got
        diffs = []
        for rel, content in got.items():
            path = os.path.join(expected_dir, rel)
            if not os.path.isfile(path):
                diffs.append("%s: no expectation yet" % rel)
                continue
            with open(path) as f:
                want_text = f.read()
            if rel.endswith(".json"):
                compare(content, json.loads(want_text), rel, diffs)
            else:
                got_rows = [r for r in csv.reader(content.splitlines())]
                want_rows = [r for r in csv.reader(want_text.splitlines())]
                compare_csv(got_rows, want_rows, rel, diffs)
        for d in diffs[:60]:
            print("%s: %s" % (name, d))
        if len(diffs) > 60:
            print("%s: ... %d differences in all" % (name, len(diffs)))
        if update:
            for rel, content in got.items():
                path = os.path.join(expected_dir, rel)
                os.makedirs(os.path.dirname(path), exist_ok=True)
                with open(path, "w") as f:
                    if rel.endswith(".json"):
                        json.dump(strip(content), f, indent=1, sort_keys=True)
                        f.write("\n")
                    else:
                        f.write(content)
            print("%s: %s (%d differences from the previous expectations)" %
                  (name, "expectations written" if diffs else "unchanged", len(diffs)))
            return 0
        print("%s: %s" % (name, "%d differences" % len(diffs) if diffs else "matches its expectations"))
        return 1 if diffs else 0
    finally:
        shutil.rmtree(work, ignore_errors=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--combwatch", default=os.path.join(ROOT, "build/combwatch"))
    ap.add_argument("--case", action="append", choices=sorted(CASES), help="default: every case")
    ap.add_argument("--update", action="store_true", help="write the expectations and show what changed")
    args = ap.parse_args()
    codes = [check_case(n, args.combwatch, args.update) for n in (args.case or sorted(CASES))]
    if args.update:
        subprocess.run(["git", "-C", ROOT, "--no-pager", "diff", "--stat", "--", os.path.join(HERE, "expected")])
    if any(c not in (0, SKIP) for c in codes):
        return 1
    return SKIP if codes and all(c == SKIP for c in codes) else 0


if __name__ == "__main__":
    sys.exit(main())
