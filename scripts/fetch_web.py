#!/usr/bin/env python3
"""Fetches a front-end library of the pages from the npm registry: OpenSeadragon
(the map page's viewer) or uPlot (the scan report's plots).

The version and its sha512 integrity are pinned in web/package-lock.json; the
tarball is downloaded with Python's standard library (no npm or Node.js is
needed on the build machine), checked against that integrity before anything
is unpacked, and its minified build, button images and licence are copied to OUT_DIR. A
tarball already in CACHE_DIR is re-checked and reused, so an offline build
works once the cache holds it (or when --cache points at a folder that does).

usage: fetch_web.py LOCK_FILE OUT_DIR CACHE_DIR [PACKAGE]   (PACKAGE: openseadragon, the default, or uplot)
Exit status 0 done, 1 failed (one-line message on stderr).
"""
import base64
import hashlib
import io
import json
import os
import shutil
import sys
import tarfile
import tempfile
import urllib.request

# Per package: where its build sits in the tarball, its licence, which files
# are copied (nothing else is ever served) and the one that must be there.
SPECS = {
    "openseadragon": {
        "prefix": "package/build/openseadragon/",
        "license": "package/LICENSE.txt",
        # The minified build, its button images and the licence.
        "keep": lambda rel, parts: rel in ("openseadragon.min.js", "LICENSE.txt") or
                                   (parts[0] == "images" and rel.endswith(".png")),
        "required": "openseadragon.min.js",
    },
    "uplot": {
        "prefix": "package/dist/",
        "license": "package/LICENSE",
        "keep": lambda rel, parts: rel in ("uPlot.iife.min.js", "uPlot.min.css", "LICENSE.txt"),
        "required": "uPlot.iife.min.js",
    },
}
PACKAGE = "openseadragon"
MAX_TARBALL_BYTES = 64 << 20


def fail(message):
    sys.stderr.write("fetch_web: %s\n" % message)
    sys.exit(1)


def pinned(lock_path):
    try:
        with open(lock_path, encoding="utf-8") as f:
            lock = json.load(f)
        entry = lock["packages"]["node_modules/" + PACKAGE]
        version, integrity = entry["version"], entry["integrity"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        fail("%s: no pinned %s (version, integrity): %s" % (lock_path, PACKAGE, e))
    if not integrity.startswith("sha512-"):
        fail("%s: %s integrity must be sha512, got %r" % (lock_path, PACKAGE, integrity[:16]))
    url = entry.get("resolved") or "https://registry.npmjs.org/%s/-/%s-%s.tgz" % (PACKAGE, PACKAGE, version)
    if not url.startswith("https://"):
        fail("%s: %s is not fetched over https: %s" % (lock_path, PACKAGE, url))
    return version, base64.b64decode(integrity[len("sha512-"):]), url


def matches(data, digest):
    return hashlib.sha512(data).digest() == digest


def download(url):
    try:
        with urllib.request.urlopen(url, timeout=60) as response:
            data = response.read(MAX_TARBALL_BYTES + 1)
    except OSError as e:
        fail("cannot download %s: %s" % (url, e))
    if len(data) > MAX_TARBALL_BYTES:
        fail("%s is larger than %d bytes" % (url, MAX_TARBALL_BYTES))
    return data


def unpack(data, out_dir):
    spec = SPECS[PACKAGE]
    parent = os.path.dirname(os.path.abspath(out_dir))
    os.makedirs(parent, exist_ok=True)
    staging = tempfile.mkdtemp(prefix=".%s-" % PACKAGE, dir=parent)
    try:
        with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tar:
            for member in tar.getmembers():
                if not member.isfile():
                    continue
                if member.name == spec["license"]:
                    relative = "LICENSE.txt"
                elif member.name.startswith(spec["prefix"]):
                    relative = member.name[len(spec["prefix"]):]
                else:
                    continue
                parts = relative.split("/")
                if ".." in parts or not spec["keep"](relative, parts):
                    continue
                target = os.path.join(staging, *parts)
                os.makedirs(os.path.dirname(target), exist_ok=True)
                with tar.extractfile(member) as src, open(target, "wb") as dst:
                    shutil.copyfileobj(src, dst)
        if not os.path.isfile(os.path.join(staging, spec["required"])):
            fail("the tarball has no %s%s" % (spec["prefix"], spec["required"]))
        shutil.rmtree(out_dir, ignore_errors=True)
        os.rename(staging, out_dir)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def main():
    global PACKAGE
    if len(sys.argv) not in (4, 5) or (len(sys.argv) == 5 and sys.argv[4] not in SPECS):
        fail("usage: fetch_web.py LOCK_FILE OUT_DIR CACHE_DIR [%s]" % "|".join(sorted(SPECS)))
    lock_path, out_dir, cache_dir = sys.argv[1:4]
    if len(sys.argv) == 5:
        PACKAGE = sys.argv[4]
    version, digest, url = pinned(lock_path)
    cached = os.path.join(cache_dir, "%s-%s.tgz" % (PACKAGE, version))
    data = None
    if os.path.isfile(cached):
        with open(cached, "rb") as f:
            data = f.read(MAX_TARBALL_BYTES + 1)
        if not matches(data, digest):
            sys.stderr.write("fetch_web: %s does not match the lock file's integrity; downloading again\n" % cached)
            data = None
    if data is None:
        data = download(url)
        if not matches(data, digest):
            fail("%s does not match the sha512 integrity in %s; refusing it" % (url, lock_path))
        os.makedirs(cache_dir, exist_ok=True)
        with open(cached + ".tmp", "wb") as f:
            f.write(data)
        os.replace(cached + ".tmp", cached)
    unpack(data, out_dir)
    print("fetch_web: %s %s -> %s" % (PACKAGE, version, out_dir))


if __name__ == "__main__":
    main()
