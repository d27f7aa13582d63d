#!/usr/bin/env python3
"""Writes the generated part of the fuzz seed corpus (tests/fuzz/corpus).

    python3 tests/fuzz/make_seeds.py [SIM_SCAN]

SIM_SCAN is the output of `combwatch sim --preset small --out SIM_SCAN`. Its
text files are cut to their first rows (the seeds stay small) and its
scan.json is given a tiny image size so that the seed frames, tiny PNG and
TIFF files written here with the standard library only, decode in full.
Without SIM_SCAN only the image seeds and the hand-shaped scans are written.
The hand-written seeds (candump lines, DBC files) are committed as they are.
"""
import json
import os
import struct
import sys
import zlib

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "corpus")
SEP = b"\n--8<--\n"  # fuzz_scan.cc's part separator
W, H = 8, 6


def png(width, height, depth=8, colour=0, rows=None):
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    bpp = (depth // 8) * {0: 1, 2: 3, 4: 2, 6: 4}[colour]
    raw = b"".join(b"\0" + bytes((x * 17 + y * 5) & 0xFF for x in range(width * bpp)) for y in range(height))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, depth, colour, 0, 0, 0)) +
            chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


def png_filtered(width, height, depth=8, parts=3):
    """Every row filter (0-4 in turn) and the image data split over `parts` IDAT chunks."""
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    bpp = depth // 8
    rows = [bytes((x * 37 + y * 11 + (x * y) % 7) & 0xFF for x in range(width * bpp)) for y in range(height)]
    out, prior = b"", bytes(width * bpp)
    for y, row in enumerate(rows):
        kind, filtered = y % 5, bytearray()
        for x, v in enumerate(row):
            a = row[x - bpp] if x >= bpp else 0
            b = prior[x]
            c = prior[x - bpp] if x >= bpp else 0
            if kind == 1: v -= a
            elif kind == 2: v -= b
            elif kind == 3: v -= (a + b) // 2
            elif kind == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                v -= a if pa <= pb and pa <= pc else (b if pb <= pc else c)
            filtered.append(v & 0xFF)
        out += bytes([kind]) + bytes(filtered)
        prior = row
    stream = zlib.compress(out)
    step = max(1, len(stream) // parts + 1)
    idats = b"".join(chunk(b"IDAT", stream[k:k + step]) for k in range(0, len(stream), step))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, depth, 0, 0, 0, 0)) +
            idats + chunk(b"IEND", b""))


def tiff(width, height, bits=8, little=True):
    e = "<" if little else ">"
    pixels = bytes((i * 7) & 0xFF for i in range(width * height * bits // 8))
    entries = [(256, 3, 1, width), (257, 3, 1, height), (258, 3, 1, bits), (259, 3, 1, 1), (262, 3, 1, 1),
               (273, 4, 1, 0), (277, 3, 1, 1), (278, 3, 1, height), (279, 4, 1, len(pixels))]
    ifd_offset = 8
    data_offset = ifd_offset + 2 + 12 * len(entries) + 4
    out = (b"II" if little else b"MM") + struct.pack(e + "HI", 42, ifd_offset) + struct.pack(e + "H", len(entries))
    for tag, kind, count, value in entries:
        if tag == 273:
            value = data_offset
        field = struct.pack(e + "H", value) + b"\0\0" if kind == 3 else struct.pack(e + "I", value)
        out += struct.pack(e + "HHI", tag, kind, count) + field
    return out + b"\0\0\0\0" + pixels


def write(sub, name, data):
    os.makedirs(os.path.join(ROOT, sub), exist_ok=True)
    with open(os.path.join(ROOT, sub, name), "wb") as f:
        f.write(data)


def head(path, rows):
    with open(path, "rb") as f:
        return b"".join(f.readlines()[:rows])


def main():
    write("image_header", "gray8.png", png(W, H))
    write("image_header", "gray16.png", png(W, H, depth=16))
    write("image_header", "rgb.png", png(W, H, colour=2))
    write("image_header", "gray8_le.tif", tiff(W, H))
    write("png", "gray8.png", png(W, H))
    write("png", "gray16.png", png(W, H, depth=16))
    write("png", "filters8.png", png_filtered(40, 25))
    write("png", "filters16.png", png_filtered(40, 25, depth=16))
    write("image_header", "gray16_be.tif", tiff(W, H, bits=16, little=False))

    meta = {"format": "combwatch-scan/1", "scan_id": "seed", "robot": "r1", "side": "A",
            "pixel_size_um": 40.0, "image_size": [W, H], "odometry": {"mm_to_px": [[25, 0], [0, 25]]}}
    frames = b"index,timestamp_ns,file\n0,1000,frame_000000.png\n1,2000,frame_000001.png\n2,3000,frame_000002.png\n"
    positions = b"timestamp_ns,x_mm,y_mm\n500,0,0\n3500,1.5,-2.25\n"
    can = b"(0.0000005) can0 310#0000000000000000\n(0.0000035) can0 310#DC050000360CFFFF\n"
    truth = b"index,a,b,tx,c,d,ty\n0,1,0,0,0,1,0\n1,1,0,4.5,0,1,0.25\n2,1,0.001,9,0,1,0.5\n"
    images = [png(W, H), png(W, H, depth=16), tiff(W, H)]
    json_text = json.dumps(meta).encode()
    write("scan", "positions_csv", SEP.join([json_text, frames, positions, b"", truth, b""] + images))
    write("scan", "can_log", SEP.join([json_text, frames, b"", can, b"", b""] + images))
    with open(os.path.join(os.path.dirname(ROOT), "corpus", "dbc", "gantry.dbc"), "rb") as f:
        dbc = f.read()
    can_dbc = b"(0.0000005) can0 310#0000000000000000\n(0.0000035) can0 310#DC050000360CFFFF\n"
    write("scan", "can_log_dbc", SEP.join([json_text, frames, b"", can_dbc, b"", dbc] + images))

    if len(sys.argv) > 1:
        sim = sys.argv[1]
        with open(os.path.join(sim, "scan.json")) as f:
            sim_meta = json.load(f)
        sim_meta["image_size"] = [W, H]
        parts = [json.dumps(sim_meta).encode(), head(os.path.join(sim, "frames.csv"), 4)]
        for name in ("positions.csv", "can.log", "truth.csv"):
            p = os.path.join(sim, name)
            parts.append(head(p, 6) if os.path.exists(p) else b"")
        parts.append(b"")
        write("scan", "sim_small", SEP.join(parts + images))
        if os.path.exists(os.path.join(sim, "can.log")):
            for i, line in enumerate(head(os.path.join(sim, "can.log"), 3).splitlines()):
                write("candump", "sim_small_%d" % i, line)


main()
