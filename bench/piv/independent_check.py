#!/usr/bin/env python3
"""chutelab piv on particle images made by a separate renderer (not chutelab's synth).

    bench/piv/independent_check.py build/apps/chutelab OUTDIR

Written apart from synth/src/particle_images.cpp, with other choices where the issue leaves
them open: a Poisson number of particles, each rendered by 8x8 sub-pixel samples of
exp(-8 r^2 / d^2) (not the erf integral), image B = image A's particles moved forward by the
displacement (not the midpoint rule), the brightest particle's peak pixel at 80 % of full scale,
Gaussian light sheet (peak exp(-2 z^2), z uniform in [-1, 1]), 8-bit by rounding. Prints, per
shift, the RMS error and the mean error (bias) of `chutelab piv` with default settings over the
nodes one final window (16 px) inside the image.
"""
import csv
import subprocess
import sys
from pathlib import Path

import numpy as np

SIZE, D, PPP, SS = 256, 2.5, 0.05, 8


def render(points, peaks, size):
    image = np.zeros((size, size))
    offsets = (np.arange(SS) + 0.5) / SS - 0.5  # sub-sample positions inside a pixel
    reach = 3
    for (x, y), peak in zip(points, peaks):
        c0, r0 = int(np.floor(x)) - reach, int(np.floor(y)) - reach
        cols = np.arange(c0, c0 + 2 * reach + 2)
        rows = np.arange(r0, r0 + 2 * reach + 2)
        sx = (cols[:, None] + offsets[None, :]).ravel() - x
        sy = (rows[:, None] + offsets[None, :]).ravel() - y
        gx = np.exp(-8 * sx**2 / D**2).reshape(len(cols), SS).mean(axis=1)
        gy = np.exp(-8 * sy**2 / D**2).reshape(len(rows), SS).mean(axis=1)
        spot = peak * np.outer(gy, gx)
        inside_r = (rows >= 0) & (rows < size)
        inside_c = (cols >= 0) & (cols < size)
        if inside_r.any() and inside_c.any():
            image[np.ix_(rows[inside_r], cols[inside_c])] += spot[np.ix_(inside_r, inside_c)]
    return image


def pair(u, v, seed):
    rng = np.random.default_rng(seed)
    margin = 12.0
    area = (SIZE + 2 * margin) ** 2
    n = rng.poisson(PPP * area)
    a = rng.uniform(-margin, SIZE + margin, size=(n, 2))
    z = rng.uniform(-1, 1, size=n)
    peaks = np.exp(-2 * z**2)
    b = a + np.array([u, v])
    ia, ib = render(a, peaks, SIZE), render(b, peaks, SIZE)
    # The brightest particle's peak pixel: render one particle at a pixel centre.
    brightest = render(np.array([[5.0, 5.0]]), np.array([1.0]), 11).max()
    scale = 0.8 * 255 / brightest
    to8 = lambda image: np.clip(np.round(image * scale), 0, 255).astype(np.uint8)
    return to8(ia), to8(ib)


def write_tiff(path, image):
    # Uncompressed 8-bit grey TIFF, written by hand so nothing but numpy is needed.
    h, w = image.shape
    data = image.tobytes()
    entries = [(256, 4, w), (257, 4, h), (258, 3, 8), (259, 3, 1), (262, 3, 1),
               (273, 4, 8 + 2 + 12 * 10 + 4), (277, 3, 1), (278, 4, h), (279, 4, len(data)),
               (284, 3, 1)]
    out = bytearray(b"II*\x00" + (8).to_bytes(4, "little"))
    out += len(entries).to_bytes(2, "little")
    for tag, kind, value in entries:
        out += tag.to_bytes(2, "little") + kind.to_bytes(2, "little") + (1).to_bytes(4, "little")
        out += value.to_bytes(4, "little") if kind == 4 else value.to_bytes(2, "little") + b"\0\0"
    out += (0).to_bytes(4, "little") + data
    Path(path).write_bytes(bytes(out))


def main():
    chutelab, out = sys.argv[1], Path(sys.argv[2])
    out.mkdir(parents=True, exist_ok=True)
    shifts = [(0.25 * k, -0.15 * k) for k in range(9)] + [(0.0, 0.11), (7.6, -3.2)]
    total2, total_n = 0.0, 0
    print("| shift (u, v) px | RMS px | bias u px | bias v px |\n|---|---|---|---|")
    for k, (u, v) in enumerate(shifts):
        a, b = pair(u, v, 40 + k)
        pa, pb, field = out / f"ind{k:02d}_a.tif", out / f"ind{k:02d}_b.tif", out / f"ind{k:02d}"
        write_tiff(pa, a)
        write_tiff(pb, b)
        subprocess.run([chutelab, "-q", "piv", str(pa), str(pb), "--out", f"{field}.h5",
                        "--csv", f"{field}.csv", "--threads", "1"], check=True)
        errors = []
        with open(f"{field}.csv") as f:
            for row in csv.DictReader(f):
                x, y = float(row["x"]), float(row["y"])
                if 16 <= x <= SIZE - 17 and 16 <= y <= SIZE - 17:
                    errors.append((float(row["u"]) - u, float(row["v"]) - v))
        e = np.array(errors)
        rms = np.sqrt((e**2).sum(axis=1).mean())
        if k < 9:
            total2 += (e**2).sum()
            total_n += len(e)
        print(f"| ({u:.2f}, {v:.2f}) | {rms:.4f} | {e[:, 0].mean():+.4f} | {e[:, 1].mean():+.4f} |")
    print(f"\nsweep (first 9 rows) RMS {np.sqrt(total2 / total_n):.4f} px")


if __name__ == "__main__":
    main()
