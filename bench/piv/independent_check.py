#!/usr/bin/env python3
"""chutelab piv on particle images made by a separate renderer (not chutelab's synth).

    bench/piv/independent_check.py build/apps/chutelab OUTDIR
    bench/piv/independent_check.py build/apps/chutelab OUTDIR noise [PEER_DIR]
    bench/piv/independent_check.py build/apps/chutelab OUTDIR clipped [PEER_DIR]
    bench/piv/independent_check.py build/apps/chutelab OUTDIR jpeg

The `jpeg` mode writes the sweep's pairs as grey JPEG (Pillow) at qualities 95, 85 and 75 beside
the lossless TIFF, and gives the RMS error and bias of each (issue 32: what JPEG's compression
costs sub-pixel displacements).

The `clipped` mode renders the same pairs with the brightest particle's peak at 3 x full scale
(issue 34: the sheet's intensity spread kept, the brighter particles' tops flat at 255); with
PEER_DIR openpiv-python's windef runs on the same files, as in the noise mode.

The `noise` mode renders the two noise rows of the side-by-side (bench/piv/piv_side_by_side.cpp)
the same independent way: 5 % Gaussian pixel noise (of full scale) and out-of-plane motion of
half the sheet's half-width (z moves by 0.5; particles drawn over z in [-2, 2] so some enter and
some leave the sheet), for a uniform (1.3, -0.7) px shift with d = 2.5 px and for the sine
u = 2 sin(2 pi y / 160), v = 2 sin(2 pi x / 160) px with d = 2.8 px (the particles' midpoints are
drawn and each image gets half the displacement there, so the truth is the flow at the node).
With PEER_DIR (../shared/peers/openpiv-python, set up as in run_side_by_side.sh) openpiv-python's
windef (32/16 px, then 16/0 px) runs on the same files.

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


def pair(u, v, seed, full_scales=0.8):
    """full_scales: the brightest particle's peak pixel in units of full scale (above 1: the
    brighter particles' tops clip at 255)."""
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
    scale = full_scales * 255 / brightest
    to8 = lambda image: np.clip(np.round(image * scale), 0, 255).astype(np.uint8)
    return to8(ia), to8(ib)


def noisy_pair(flow, d, seed):
    rng = np.random.default_rng(seed)
    margin = 12.0
    n = rng.poisson(2 * PPP * (SIZE + 2 * margin) ** 2)  # z over [-2, 2]: twice the sheet
    mid = rng.uniform(-margin, SIZE + margin, size=(n, 2))
    z = rng.uniform(-2, 2, size=n)
    disp = flow(mid[:, 0], mid[:, 1])
    global D
    saved, D = D, d
    try:
        ia = render(mid - 0.5 * disp, np.exp(-2 * z**2), SIZE)
        ib = render(mid + 0.5 * disp, np.exp(-2 * (z + 0.5) ** 2), SIZE)
        brightest = render(np.array([[5.0, 5.0]]), np.array([1.0]), 11).max()
    finally:
        D = saved
    scale = 0.8 * 255 / brightest
    to8 = lambda image: np.clip(np.round(image * scale + rng.normal(0, 0.05 * 255, image.shape)),
                                0, 255).astype(np.uint8)
    return to8(ia), to8(ib)


def field_errors(path, flow, peer=False):
    errors = []
    rows = np.loadtxt(path, comments="#", delimiter=None if peer else ",", skiprows=0 if peer else 1)
    if peer:  # x y u v flags mask; y up from the bottom row, v negated, labels at w/2
        x, y, u, v = rows[:, 0], rows[:, 1], rows[:, 2], -rows[:, 3]
        y = y.min() + y.max() - y
        best = None
        for offset in (0.0, 0.5):
            xs, ys = x - offset, y - offset
            keep = (xs >= 16) & (xs <= SIZE - 17) & (ys >= 16) & (ys <= SIZE - 17)
            t = flow(xs[keep], ys[keep])
            e = np.stack([u[keep] - t[:, 0], v[keep] - t[:, 1]], axis=1)
            if best is None or (e**2).sum(axis=1).mean() < (best**2).sum(axis=1).mean():
                best = e
        return best
    x, y, u, v = rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3]
    keep = (x >= 16) & (x <= SIZE - 17) & (y >= 16) & (y <= SIZE - 17)
    t = flow(x[keep], y[keep])
    return np.stack([u[keep] - t[:, 0], v[keep] - t[:, 1]], axis=1)


def noise_main(chutelab, out, peer):
    import os
    k = 2 * np.pi / 160
    cases = [("uniform (1.3, -0.7) px, d = 2.5 px",
              lambda x, y: np.stack([np.full_like(x, 1.3), np.full_like(x, -0.7)], axis=-1), 2.5),
             ("sine 2 px / 160 px, d = 2.8 px",
              lambda x, y: np.stack([2 * np.sin(k * y), 2 * np.sin(k * x)], axis=-1), 2.8)]
    print("| case (5 % noise, out-of-plane 1/2 half-width), 3 pairs | chutelab RMS px | "
          "outliers > 0.5 px | openpiv-python RMS px | outliers |\n|---|---|---|---|---|")
    for c, (name, flow, d) in enumerate(cases):
        ours, theirs = [], []
        for seed in range(3):
            a, b = noisy_pair(flow, d, 60 + 10 * c + seed)
            stem = f"noise{c}{seed}"
            write_tiff(out / f"{stem}_a.tif", a)
            write_tiff(out / f"{stem}_b.tif", b)
            subprocess.run([chutelab, "-q", "piv", str(out / f"{stem}_a.tif"),
                            str(out / f"{stem}_b.tif"), "--out", str(out / f"{stem}.h5"),
                            "--csv", str(out / f"{stem}.csv"), "--threads", "1"], check=True)
            ours.append(field_errors(out / f"{stem}.csv", flow))
            if peer:
                env = dict(os.environ, OPENPIV_SRC=peer, OMP_NUM_THREADS="1")
                subprocess.run(["/usr/bin/python3", f"{peer}/run_windef.py", str(out),
                                f"{stem}_a.tif", f"{stem}_b.tif", str(out), stem, "32,16",
                                "16,0"], check=True, env=env, capture_output=True)
                theirs.append(field_errors(out / f"OpenPIV_results_16_{stem}" /
                                           "field_A0000.txt", flow, peer=True))
        stat = lambda es: (np.sqrt((np.concatenate(es) ** 2).sum(axis=1).mean()),
                           int((np.hypot(*np.concatenate(es).T) > 0.5).sum()))
        o = stat(ours)
        t = stat(theirs) if peer else (float("nan"), 0)
        print(f"| {name} | {o[0]:.4f} | {o[1]} | {t[0]:.4f} | {t[1] if peer else ''} |")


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


def sweep_errors(chutelab, out, stem, u, v, a, b, write):
    pa, pb = out / f"{stem}_a", out / f"{stem}_b"
    pa, pb = write(pa, a), write(pb, b)
    subprocess.run([chutelab, "-q", "piv", str(pa), str(pb), "--out", str(out / f"{stem}.h5"),
                    "--csv", str(out / f"{stem}.csv"), "--threads", "1"], check=True,
                   capture_output=True)
    uniform = lambda x, y: np.stack([np.full_like(x, u), np.full_like(x, v)], axis=-1)
    return field_errors(out / f"{stem}.csv", uniform)


def jpeg_main(chutelab, out):
    from PIL import Image

    def tiff(path, image):
        write_tiff(path.with_suffix(".tif"), image)
        return path.with_suffix(".tif")

    def jpeg(quality):
        def write(path, image):
            Image.fromarray(image).save(path.with_suffix(".jpg"), quality=quality)
            return path.with_suffix(".jpg")
        return write

    shifts = [(0.25 * k, -0.15 * k) for k in range(9)]
    print("| images | sweep 0-2 px RMS | bias u px | bias v px | (7.6, -3.2) px RMS |\n"
          "|---|---|---|---|---|")
    for name, write in [("TIFF (lossless)", tiff), ("JPEG quality 95", jpeg(95)),
                        ("JPEG quality 85", jpeg(85)), ("JPEG quality 75", jpeg(75))]:
        errors = []
        for k, (u, v) in enumerate(shifts):
            a, b = pair(u, v, 40 + k)
            errors.append(sweep_errors(chutelab, out, f"jpeg{k:02d}", u, v, a, b, write))
        e = np.concatenate(errors)
        a, b = pair(7.6, -3.2, 50)
        big = sweep_errors(chutelab, out, "jpeg_big", 7.6, -3.2, a, b, write)
        print(f"| {name} | {np.sqrt((e**2).sum(axis=1).mean()):.4f} | {e[:, 0].mean():+.4f} | "
              f"{e[:, 1].mean():+.4f} | {np.sqrt((big**2).sum(axis=1).mean()):.4f} |")


def main():
    chutelab, out = sys.argv[1], Path(sys.argv[2])
    out.mkdir(parents=True, exist_ok=True)
    if len(sys.argv) > 3 and sys.argv[3] == "jpeg":
        jpeg_main(chutelab, out)
        return
    if len(sys.argv) > 3 and sys.argv[3] == "noise":
        noise_main(chutelab, out, sys.argv[4] if len(sys.argv) > 4 else None)
        return
    full_scales, peer = 0.8, None
    if len(sys.argv) > 3 and sys.argv[3] == "clipped":
        full_scales = 3.0
        peer = sys.argv[4] if len(sys.argv) > 4 else None
    shifts = [(0.25 * k, -0.15 * k) for k in range(9)] + [(0.0, 0.11), (7.6, -3.2)]
    if full_scales > 1:
        a, _ = pair(*shifts[0], 40, full_scales)
        print(f"clipped tops: {100 * np.mean(a == 255):.1f} % of the pixels at full scale\n")
    total2, total_n, peer2, peer_n = 0.0, 0, 0.0, 0
    print("| shift (u, v) px | RMS px | bias u px | bias v px | openpiv-python RMS px |\n"
          "|---|---|---|---|---|")
    for k, (u, v) in enumerate(shifts):
        a, b = pair(u, v, 40 + k, full_scales)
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
        theirs = ""
        if peer:
            import os
            stem = f"ind{k:02d}"
            env = dict(os.environ, OPENPIV_SRC=peer, OMP_NUM_THREADS="1")
            subprocess.run(["/usr/bin/python3", f"{peer}/run_windef.py", str(out), pa.name, pb.name,
                            str(out), stem, "32,16", "16,0"], check=True, env=env,
                           capture_output=True)
            uniform = lambda x, y: np.stack([np.full_like(x, u), np.full_like(x, v)], axis=-1)
            p = field_errors(out / f"OpenPIV_results_16_{stem}" / "field_A0000.txt", uniform,
                             peer=True)
            theirs = f"{np.sqrt((p**2).sum(axis=1).mean()):.4f}"
            if k < 9:
                peer2 += (p**2).sum()
                peer_n += len(p)
        if k < 9:
            total2 += (e**2).sum()
            total_n += len(e)
        print(f"| ({u:.2f}, {v:.2f}) | {rms:.4f} | {e[:, 0].mean():+.4f} | {e[:, 1].mean():+.4f} | "
              f"{theirs} |")
    print(f"\nsweep (first 9 rows) RMS {np.sqrt(total2 / total_n):.4f} px" +
          (f", openpiv-python {np.sqrt(peer2 / peer_n):.4f} px" if peer_n else ""))


if __name__ == "__main__":
    main()
