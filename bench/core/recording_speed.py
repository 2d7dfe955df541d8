#!/usr/bin/python3
"""`chutelab piv --sequence` on a 1-MP recording as one Phantom .cine against the same frames
as PNG files (issue 32's bound): pairs/s as a whole process and peak RSS, at two frame counts.

    bench/core/recording_speed.py build/apps/chutelab OUTDIR [FRAMES ...]   (default 200 2000)

The .cine is written here by the Cine File Format Manual's layout (CINEFILEHEADER, BITMAPINFO-
HEADER, the SETUP fields chutelab reads, the 64-bit image offsets, each image after its 8-byte
annotation, 8-bit rows bottom-up), apart from the test writer of tests/core. Frames: one
1024 x 1024 particle image (d = 2.5 px, 0.05 particles a pixel) shifted by whole pixels, 1 px
a frame down and right. Each command runs with --threads 2, alternating cine and PNG, twice;
the best wall time is kept. Prints Markdown.
"""
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from PIL import Image

SIZE = 1024


def base_image(seed=1):
    rng = np.random.default_rng(seed)
    n = int(0.05 * SIZE * SIZE)
    x, y = rng.uniform(0, SIZE, n), rng.uniform(0, SIZE, n)
    peak = rng.uniform(60, 220, n)
    image = np.zeros((SIZE, SIZE))
    for dx in range(-3, 4):
        for dy in range(-3, 4):
            cx, cy = np.floor(x).astype(int) + dx, np.floor(y).astype(int) + dy
            w = peak * np.exp(-8 * ((cx + 0.5 - x) ** 2 + (cy + 0.5 - y) ** 2) / 2.5**2)
            keep = (cx >= 0) & (cx < SIZE) & (cy >= 0) & (cy < SIZE)
            np.add.at(image, (cy[keep], cx[keep]), w[keep])
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def frame(base, k):
    return np.roll(base, (k, k), axis=(0, 1))


def write_cine(path, base, frames, rate=2000):
    header = bytearray(44 + 40 + 1000)
    le = lambda v, n: int(v).to_bytes(n, "little")
    header[0:2] = b"CI"
    header[2:4] = le(44, 2)          # Headersize
    header[4:6] = le(2, 2)           # Compression: raw
    header[6:8] = le(1, 2)           # Version
    header[12:16] = le(frames, 4)    # ImageCount
    header[16:20] = le(0, 4)         # FirstImageNo
    header[20:24] = le(frames, 4)    # TotalImageCount
    header[24:28] = le(44, 4)        # OffImageHeader
    header[28:32] = le(84, 4)        # OffSetup
    off_offsets = len(header)
    header[32:36] = le(off_offsets, 4)
    bmp = 44
    header[bmp:bmp + 4] = le(40, 4)
    header[bmp + 4:bmp + 8] = le(SIZE, 4)
    header[bmp + 8:bmp + 12] = le(SIZE, 4)
    header[bmp + 12:bmp + 14] = le(1, 2)
    header[bmp + 14:bmp + 16] = le(8, 2)
    header[bmp + 20:bmp + 24] = le(SIZE * SIZE, 4)
    setup = 84
    header[setup + 140:setup + 142] = b"ST"
    header[setup + 142:setup + 144] = le(1000, 2)
    header[setup + 768:setup + 772] = le(rate, 4)
    header[setup + 896:setup + 900] = le(8, 4)
    first = off_offsets + 8 * frames
    image = 8 + SIZE * SIZE
    offsets = np.arange(frames, dtype="<u8") * image + first
    annotation = le(8, 4) + le(SIZE * SIZE, 4)
    with open(path, "wb") as out:
        out.write(header)
        out.write(offsets.tobytes())
        for k in range(frames):
            out.write(annotation)
            out.write(frame(base, k)[::-1].tobytes())  # bottom-up rows


def run(cmd):
    start = time.perf_counter()
    done = subprocess.run(["/usr/bin/time", "-v", *cmd], capture_output=True, text=True)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(done.stderr)
    rss = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", done.stderr).group(1))
    return wall, rss / 1024


def main():
    chutelab, out = sys.argv[1], Path(sys.argv[2])
    counts = [int(n) for n in sys.argv[3:]] or [200, 2000]
    out.mkdir(parents=True, exist_ok=True)
    base = base_image()
    print("| frames (pairs) | source | mode | wall s | pairs/s | peak RSS MB | input on disk |")
    print("|---|---|---|---|---|---|---|")
    for n in counts:
        cine = out / f"rec{n}.cine"
        if not cine.exists():
            write_cine(cine, base, n)
        pngs = out / f"png{n}"
        if not (pngs / f"{n - 1:05d}.png").exists():
            pngs.mkdir(exist_ok=True)
            for k in range(n):
                Image.fromarray(frame(base, k)).save(pngs / f"{k:05d}.png")
        png_bytes = sum(p.stat().st_size for p in pngs.glob("*.png"))
        for mode, extra in (("every pair's field", []), ("ensemble", ["--ensemble"])):
            best = {}
            for _ in range(2):
                for source, pattern in (("cine", str(cine)), ("PNG", str(pngs / "%05d.png"))):
                    wall, rss = run([chutelab, "-q", "piv", "--sequence", pattern, "--threads",
                                     "2", "--out", str(out / "field.h5"), *extra])
                    if source not in best or wall < best[source][0]:
                        best[source] = (wall, rss)
            for source in ("cine", "PNG"):
                wall, rss = best[source]
                size = cine.stat().st_size if source == "cine" else png_bytes
                print(f"| {n} ({n // 2}) | {source} | {mode} | {wall:.1f} | {n / 2 / wall:.1f} | "
                      f"{rss:.0f} | {size / 1e6:.0f} MB |")


if __name__ == "__main__":
    main()
