#!/usr/bin/env python3
"""Fetches the map page's front-end library (OpenSeadragon) from the npm registry.

The version and its sha512 integrity are pinned in web/package-lock.json; the
tarball is downloaded with Python's standard library (no npm or Node.js is
needed on the build machine), checked against that integrity before anything
is unpacked, and its minified build, button images and licence are copied to OUT_DIR. A
tarball already in CACHE_DIR is re-checked and reused, so an offline build
works once the cache holds it (or when --cache points at a folder that does).

usage: fetch_web.py LOCK_FILE OUT_DIR CACHE_DIR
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

PACKAGE = "openseadragon"
BUILD_PREFIX = "package/build/openseadragon/"
LICENSE = "package/LICENSE.txt"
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
    parent = os.path.dirname(os.path.abspath(out_dir))
    os.makedirs(parent, exist_ok=True)
    staging = tempfile.mkdtemp(prefix=".openseadragon-", dir=parent)
    try:
        with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tar:
            for member in tar.getmembers():
                if not member.isfile():
                    continue
                if member.name == LICENSE:
                    relative = "LICENSE.txt"
                elif member.name.startswith(BUILD_PREFIX):
                    relative = member.name[len(BUILD_PREFIX):]
                else:
                    continue
                parts = relative.split("/")
                # The minified build, its button images and the licence: nothing else is served.
                if ".." in parts or not (relative in ("openseadragon.min.js", "LICENSE.txt") or
                                         (parts[0] == "images" and relative.endswith(".png"))):
                    continue
                target = os.path.join(staging, *parts)
                os.makedirs(os.path.dirname(target), exist_ok=True)
                with tar.extractfile(member) as src, open(target, "wb") as dst:
                    shutil.copyfileobj(src, dst)
        if not os.path.isfile(os.path.join(staging, "openseadragon.min.js")):
            fail("the tarball has no %sopenseadragon.min.js" % BUILD_PREFIX)
        shutil.rmtree(out_dir, ignore_errors=True)
        os.rename(staging, out_dir)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def main():
    if len(sys.argv) != 4:
        fail("usage: fetch_web.py LOCK_FILE OUT_DIR CACHE_DIR")
    lock_path, out_dir, cache_dir = sys.argv[1:]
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
