#!/usr/bin/env python3
"""Which top-level folders include which, from the sources (#include "x/...").

    python3 scripts/include_graph.py [--check]

Prints one line per folder: the folders its .cc/.h files include, with a count.
With --check, exits 1 when an include points outward (../shared/ARCHITECTURE.md:
core knows no driver, daemon or exporter; sim knows core; drivers know core;
diagnostics knows core; nothing shipped knows bench/ or tests/), listing each.
"""
import os
import re
import sys
from collections import defaultdict

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FOLDERS = ["core", "sim", "drivers", "diagnostics", "daemon", "bench", "tests", "web"]
# What each folder may include besides itself ("combwatch" is the generated
# version header of the build tree).
ALLOWED = {
    "core": {"combwatch"},
    "sim": {"core"},
    "drivers": {"core"},
    "diagnostics": {"core", "combwatch"},
    "daemon": {"core", "sim", "drivers", "diagnostics", "combwatch"},
    "bench": {"core", "sim", "drivers", "diagnostics", "daemon", "combwatch"},
    "tests": (set(FOLDERS) - {"bench"}) | {"combwatch"},  # bench fixtures belong in a test-support library
    "web": set(),
}
INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"/]+)/')


def main():
    edges = defaultdict(lambda: defaultdict(int))
    outward = []
    for folder in FOLDERS:
        for dirpath, _, files in os.walk(os.path.join(ROOT, folder)):
            for name in files:
                if not name.endswith((".cc", ".h", ".h.in")):
                    continue
                path = os.path.join(dirpath, name)
                with open(path, errors="replace") as f:
                    for number, line in enumerate(f, 1):
                        m = INCLUDE.match(line)
                        if not m or m.group(1) == folder:
                            continue
                        edges[folder][m.group(1)] += 1
                        if m.group(1) not in ALLOWED[folder]:
                            outward.append(f"{os.path.relpath(path, ROOT)}:{number}: {line.strip()}")
    for folder in FOLDERS:
        row = ", ".join(f"{k} ({v})" for k, v in sorted(edges[folder].items())) or "-"
        print(f"{folder:12s} includes {row}")
    if outward:
        print(f"\n{len(outward)} include(s) pointing outward:")
        for o in outward:
            print("  " + o)
    if "--check" in sys.argv and outward:
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
