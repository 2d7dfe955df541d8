#!/usr/bin/env python3
"""chutelab piv on particle images made by a separate renderer (not chutelab's synth).

    bench/piv/independent_check.py build/apps/chutelab OUTDIR
    bench/piv/independent_check.py build/apps/chutelab OUTDIR noise [PEER_DIR]
    bench/piv/independent_check.py build/apps/chutelab OUTDIR clipped [PEER_DIR]
    bench/piv/independent_check.py build/apps/chutelab OUTDIR jpeg
    bench/piv/independent_check.py build/apps/chutelab OUTDIR large [PEER_DIR]
    bench/piv/independent_check.py build/apps/chutelab OUTDIR turbulent [PEER_DIR] [SETTINGS]

The `turbulent` mode (issue 34's strong gradients; 256 x 256 px) renders divergence-free random-
phase fields, a streamfunction with the 2-D turbulence spectrum E(k) ~ k^4 / (1 + (k/k0)^2)^3.5
(k^-3 above the peak, cut off at a 6 px wavelength), its peak k0 set so that the RMS
displacement gradient (the four components' RMS) has the row's value: 0.08 (mild) to 0.25 px/px
at 1.5-2 px RMS displacement, as the published DNS and isotropic-turbulence sets have. 0.08 ppp,
particle diameters uniform in 1-4 px, 1 % noise, the midpoint rule. Nodes one final window inside
the image are scored against the field averaged over the final 16 px window, as the published
sets are scored; `off > 1 px` is the share of those nodes off by more than 1 px, `replaced` the
share chutelab flags 1. SETTINGS: extra `chutelab piv` arguments (e.g. "--set piv.x=y").

The `large` mode (issue 34's large displacements; 800 x 400 px) renders three flows, each clean
(1 % noise) and with 20 % noise (of the brightest particle's peak) and 20 % of image A's
particles lost out of the sheet: a Lamb-Oseen vortex (peak 12 px at r = 80 px) in a 15 px
stream (peak 27 px, mean 16 px); a uniform (35, -6) px shift; potential flow past a staggered
pair of cylinders (radius 40 px, centres (200, 110) and (300, 290) px, free stream 13.5 px:
mean 13.4 px, peak 27.3 px at the flanks, gradients to 0.3 px/px within a window of the walls),
no particles inside them, scored on the nodes farther than 12 px from a wall (their final
window wholly in the flow), and again with chutelab given the cylinders' mask. Nodes one final
window inside the image.

The `jpeg` mode writes the sweep's pairs as grey JPEG (Pillow) at qualities 95, 85 and 75 beside
the lossless TIFF, and gives the RMS error and bias of each (issue 32: what JPEG's compression
costs sub-pixel displacements).

The `clipped` mode renders the same pairs with the brightest particle's peak at 3 x full scale
(issue 34: the sheet's intensity spread kept, the brighter particles' tops flat at 255); with
PEER_DIR openpiv-python's windef runs on the same files, as in the noise mode.

The `noise` mode (SEEDS in the environment: pairs per row, 3) renders the two noise rows of the
side-by-side (bench/piv/piv_side_by_side.cpp)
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
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

SIZE, D, PPP, SS = 256, 2.5, 0.05, 8


def render(points, peaks, size):
    """size: side of a square image, or (height, width)."""
    h, w = (size, size) if np.isscalar(size) else size
    image = np.zeros((h, w))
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
        inside_r = (rows >= 0) & (rows < h)
        inside_c = (cols >= 0) & (cols < w)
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
    k = 2 * np.pi / 160
    cases = [("uniform (1.3, -0.7) px, d = 2.5 px",
              lambda x, y: np.stack([np.full_like(x, 1.3), np.full_like(x, -0.7)], axis=-1), 2.5),
             ("sine 2 px / 160 px, d = 2.8 px",
              lambda x, y: np.stack([2 * np.sin(k * y), 2 * np.sin(k * x)], axis=-1), 2.8)]
    print("| case (5 % noise, out-of-plane 1/2 half-width), 3 pairs | chutelab RMS px | "
          "outliers > 0.5 px | openpiv-python RMS px | outliers |\n|---|---|---|---|---|")
    for c, (name, flow, d) in enumerate(cases):
        ours, theirs = [], []
        for seed in range(int(os.environ.get("SEEDS", 3))):
            a, b = noisy_pair(flow, d, 60 + 10 * c + seed)
            stem = f"noise{c}{seed}"
            write_tiff(out / f"{stem}_a.tif", a)
            write_tiff(out / f"{stem}_b.tif", b)
            subprocess.run([chutelab, "-q", "piv", str(out / f"{stem}_a.tif"),
                            str(out / f"{stem}_b.tif"), "--out", str(out / f"{stem}.h5"),
                            "--csv", str(out / f"{stem}.csv"), "--threads", "1"], check=True)
            ours.append(field_errors(out / f"{stem}.csv", flow))
            if peer:
                run_openpiv(peer, out, stem)
                theirs.append(field_errors(out / f"OpenPIV_results_16_{stem}" /
                                           "field_A0000.txt", flow, peer=True))
        stat = lambda es: (np.sqrt((np.concatenate(es) ** 2).sum(axis=1).mean()),
                           int((np.hypot(*np.concatenate(es).T) > 0.5).sum()))
        o = stat(ours)
        t = stat(theirs) if peer else (float("nan"), 0)
        print(f"| {name} | {o[0]:.4f} | {o[1]} | {t[0]:.4f} | {t[1] if peer else ''} |")


def run_openpiv(peer, out, stem, a=None, b=None):
    """openpiv-python windef 32 -> 16 px on out/a and out/b (default <stem>_a.tif, _b.tif), one
    thread; its field lands in out/OpenPIV_results_16_<stem>/field_A0000.txt."""
    env = dict(os.environ, OPENPIV_SRC=peer, OMP_NUM_THREADS="1")
    subprocess.run(["/usr/bin/python3", f"{peer}/run_windef.py", str(out), a or f"{stem}_a.tif",
                    b or f"{stem}_b.tif", str(out), stem, "32,16", "16,0"], check=True, env=env,
                   capture_output=True)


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


# Two cylinders across the stream: each a doublet in the free stream U (the superposition is not
# the exact two-cylinder flow, but an analytic field with the same speeds and gradients).
CYLINDERS, RADIUS, STREAM, WIDE = ((200.0, 110.0), (300.0, 290.0)), 40.0, 13.5, (400, 800)


def cylinders_flow(x, y):
    u = np.full_like(x, STREAM, dtype=float)
    v = np.zeros_like(u)
    for cx, cy in CYLINDERS:
        dx, dy = x - cx, y - cy
        r4 = np.maximum((dx**2 + dy**2) ** 2, 1e-9)
        u -= STREAM * RADIUS**2 * (dx**2 - dy**2) / r4
        v -= STREAM * RADIUS**2 * 2 * dx * dy / r4
    return np.stack([u, v], axis=-1)


def outside_cylinders(x, y, clearance):
    return np.all([np.hypot(x - cx, y - cy) > RADIUS + clearance for cx, cy in CYLINDERS], axis=0)


def vortex_flow(x, y):
    """A Lamb-Oseen vortex (peak 12 px at r = 80 px) in a 15 px stream: peak 27 px, no walls."""
    a, peak, r0 = 1.25643, 12.0, 80.0
    dx, dy = x - 400.0, y - 200.0
    r2 = np.maximum(dx**2 + dy**2, 1e-12)
    omega = peak * (1 + 0.5 / a) * r0 * -np.expm1(-a * r2 / r0**2) / r2
    return np.stack([15.0 - omega * dy, omega * dx], axis=-1)


def shift_flow(x, y):
    return np.stack([np.full_like(x, 35.0), np.full_like(x, -6.0)], axis=-1)


def wide_pair(seed, noise, loss, flow, walls):
    """walls: no particles inside the cylinders."""
    rng = np.random.default_rng(seed)
    h, w = WIDE
    margin = 45.0
    inside = lambda p: outside_cylinders(p[:, 0], p[:, 1], 0.0) if walls else np.ones(len(p), bool)
    spread = lambda n: np.stack([rng.uniform(-margin, w + margin, n),
                                 rng.uniform(-margin, h + margin, n)], 1)
    mid = spread(rng.poisson(PPP * (w + 2 * margin) * (h + 2 * margin)))
    mid = mid[inside(mid)]
    disp = flow(mid[:, 0], mid[:, 1])
    a, b = mid - 0.5 * disp, mid + 0.5 * disp
    # Loss: that share of A's particles is not in B; as many new ones appear in B elsewhere.
    lost = rng.uniform(size=len(mid)) < loss
    fresh = spread(lost.sum())
    fresh = fresh[inside(fresh)]
    fresh = fresh + 0.5 * flow(fresh[:, 0], fresh[:, 1])
    peaks = np.exp(-2 * rng.uniform(-1, 1, len(mid)) ** 2)
    ia = render(a, peaks, WIDE)
    ib = render(np.concatenate([b[~lost], fresh]),
                np.concatenate([peaks[~lost], np.exp(-2 * rng.uniform(-1, 1, len(fresh)) ** 2)]),
                WIDE)
    brightest = render(np.array([[5.0, 5.0]]), np.array([1.0]), 11).max()
    scale = 0.8 * 255 / brightest
    to8 = lambda image: np.clip(np.round(image * scale + rng.normal(0, noise * 0.8 * 255,
                                                                    image.shape)),
                                0, 255).astype(np.uint8)
    return to8(ia), to8(ib)


def wide_errors(path, flow, walls, peer=False):
    h, w = WIDE
    rows = np.loadtxt(path, comments="#", delimiter=None if peer else ",",
                      skiprows=0 if peer else 1)
    x, y, u, v = rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3]
    candidates = [(x, y, u, v)]
    if peer:  # y up from the bottom row, v negated, labels at w/2 or w/2 - 1/2
        y = y.min() + y.max() - y
        candidates = [(x - o, y - o, u, -v) for o in (0.0, 0.5)]
    best = None
    for x, y, u, v in candidates:
        keep = (x >= 16) & (x <= w - 17) & (y >= 16) & (y <= h - 17)
        if walls:
            keep &= outside_cylinders(x, y, 12)
        t = flow(x[keep], y[keep])
        e = np.stack([u[keep] - t[:, 0], v[keep] - t[:, 1]], axis=1)
        if best is None or (e**2).sum(axis=1).mean() < (best**2).sum(axis=1).mean():
            best = e
    return best


def large_main(chutelab, out, peer):
    print("| case (3 pairs, 800 x 400 px) | chutelab RMS px | off > 1 px | "
          "openpiv-python RMS px | off > 1 px |\n|---|---|---|---|---|")
    cases = [("vortex in a stream, peak 27 px, 1 % noise", vortex_flow, False, 0.01, 0.0),
             ("vortex in a stream, 20 % noise, 20 % loss", vortex_flow, False, 0.2, 0.2),
             ("uniform (35, -6) px, 1 % noise", shift_flow, False, 0.01, 0.0),
             ("uniform (35, -6) px, 20 % noise, 20 % loss", shift_flow, False, 0.2, 0.2),
             ("two cylinders, peak 27 px, 1 % noise", cylinders_flow, True, 0.01, 0.0),
             ("two cylinders, 20 % noise, 20 % loss", cylinders_flow, True, 0.2, 0.2)]
    # The cylinders again with chutelab given their mask (openpiv-python's rows unchanged).
    y, x = np.mgrid[0:WIDE[0], 0:WIDE[1]].astype(float)
    write_tiff(out / "cylinders_mask.tif", (255 * outside_cylinders(x, y, 0.0)).astype(np.uint8))
    cases += [(name + ", chutelab masked", flow, "masked", noise, loss)
              for name, flow, _, noise, loss in cases[4:]]
    for c, (name, flow, walls, noise, loss) in enumerate(cases):
        mask = ["--mask", str(out / "cylinders_mask.tif")] if walls == "masked" else []
        c = c if walls != "masked" else c - 2  # the same images as the unmasked rows
        ours, theirs = [], []
        for seed in range(3):
            a, b = wide_pair(80 + 10 * c + seed, noise, loss, flow, walls)
            stem = f"large{c}{seed}"
            write_tiff(out / f"{stem}_a.tif", a)
            write_tiff(out / f"{stem}_b.tif", b)
            subprocess.run([chutelab, "-q", "piv", str(out / f"{stem}_a.tif"),
                            str(out / f"{stem}_b.tif"), "--out", str(out / f"{stem}.h5"),
                            "--csv", str(out / f"{stem}.csv"), "--threads", "1"] + mask,
                           check=True)
            ours.append(wide_errors(out / f"{stem}.csv", flow, bool(walls)))
            if peer:
                run_openpiv(peer, out, stem)
                theirs.append(wide_errors(out / f"OpenPIV_results_16_{stem}" /
                                          "field_A0000.txt", flow, bool(walls), peer=True))
        stat = lambda es: (np.sqrt((np.concatenate(es) ** 2).sum(axis=1).mean()),
                           100 * np.mean(np.hypot(*np.concatenate(es).T) > 1.0))
        o = stat(ours)
        t = f"{stat(theirs)[0]:.4f} | {stat(theirs)[1]:.2f} %" if peer else " | "
        print(f"| {name} | {o[0]:.4f} | {o[1]:.2f} % | {t} |")


TURBULENT = 256


def turbulent_field(seed, rms_disp, rms_grad):
    """u, v (px) on a periodic 512 x 512 px grid whose [0, 256) corner is the image: a random-
    phase streamfunction, the peak wavenumber bisected for the RMS gradient, then scaled."""
    n = 512
    rng = np.random.default_rng(seed)
    k = np.fft.fftfreq(n)
    kx, ky = np.meshgrid(k, k)
    kk = np.hypot(kx, ky)
    phase = np.exp(2j * np.pi * rng.uniform(size=(n, n)))
    kk[0, 0] = 1.0

    def velocity(k0):
        energy = kk**4 / (1 + (kk / k0) ** 2) ** 3.5 * np.exp(-((kk * 6.0) ** 2))
        psi = phase * np.sqrt(energy / kk**3)  # E(k) dk ~ k |u_k|^2 2 pi k dk, u_k = k psi_k
        psi[0, 0] = 0
        u = np.real(np.fft.ifft2(2j * np.pi * ky * psi))
        v = np.real(np.fft.ifft2(-2j * np.pi * kx * psi))
        return u, v

    def ratio(u, v):
        grads = [np.gradient(c, axis=a) for c in (u, v) for a in (0, 1)]
        return np.sqrt(np.sum([np.mean(g**2) for g in grads])) / np.sqrt(np.mean(u**2 + v**2))

    target = rms_grad / rms_disp
    lo, hi = 1 / 400, 1 / 8
    for _ in range(30):  # the gradient-to-displacement ratio grows with k0
        mid = np.sqrt(lo * hi)
        lo, hi = (mid, hi) if ratio(*velocity(mid)) < target else (lo, mid)
    u, v = velocity(np.sqrt(lo * hi))
    scale = rms_disp / np.sqrt(np.mean(u**2 + v**2))
    return u * scale, v * scale


def turbulent_pair(seed, u, v):
    from scipy.ndimage import map_coordinates
    rng = np.random.default_rng(seed)
    margin = 12.0
    n = rng.poisson(0.08 * (TURBULENT + 2 * margin) ** 2)
    mid = rng.uniform(-margin, TURBULENT + margin, size=(n, 2))
    at = lambda c, p: map_coordinates(c, [p[:, 1], p[:, 0]], order=3, mode="grid-wrap")
    disp = np.stack([at(u, mid), at(v, mid)], axis=1)
    d = rng.uniform(1.0, 4.0, n)
    peaks = np.exp(-2 * rng.uniform(-1, 1, n) ** 2)
    global D
    images = []
    try:
        for points in (mid - 0.5 * disp, mid + 0.5 * disp):
            image = np.zeros((TURBULENT, TURBULENT))
            for size in np.unique(np.round(d, 1)):  # render() draws one diameter at a time
                D = size
                pick = np.round(d, 1) == size
                image += render(points[pick], peaks[pick], TURBULENT)
            images.append(image)
        D = 2.5
        brightest = render(np.array([[5.0, 5.0]]), np.array([1.0]), 11).max()
    finally:
        D = 2.5
    scale = 0.8 * 255 / brightest
    to8 = lambda image: np.clip(np.round(image * scale + rng.normal(0, 0.01 * 255, image.shape)),
                                0, 255).astype(np.uint8)
    return to8(images[0]), to8(images[1])


def turbulent_errors(path, u, v, peer=False):
    """Errors against the field averaged over the final 16 px window at each interior node,
    and the nodes' flags."""
    rows = np.loadtxt(path, comments="#", delimiter=None if peer else ",",
                      skiprows=0 if peer else 1)
    x, y, mu, mv, flag = rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3], rows[:, 4]
    candidates = [(x, y, mu, mv)]
    if peer:  # y up from the bottom row, v negated, labels at w/2 or w/2 - 1/2
        y = y.min() + y.max() - y
        candidates = [(x - o, y - o, mu, -mv) for o in (0.0, 0.5)]
    # Window sums by an integral image: the window of a node at x holds the 16 pixels from
    # round(x - 7.5).
    sums = [np.pad(c[:TURBULENT, :TURBULENT], ((1, 0), (1, 0))).cumsum(0).cumsum(1) for c in (u, v)]
    best = None
    for x, y, mu, mv in candidates:
        keep = (x >= 16) & (x <= TURBULENT - 17) & (y >= 16) & (y <= TURBULENT - 17)
        c0 = np.round(x[keep] - 7.5).astype(int)
        r0 = np.round(y[keep] - 7.5).astype(int)
        box = lambda s: (s[r0 + 16, c0 + 16] - s[r0, c0 + 16] - s[r0 + 16, c0] + s[r0, c0]) / 256
        e = np.stack([mu[keep] - box(sums[0]), mv[keep] - box(sums[1])], axis=1)
        if best is None or (e**2).sum(axis=1).mean() < (best[0] ** 2).sum(axis=1).mean():
            best = (e, flag[keep])
    return best


def turbulent_main(chutelab, out, peer, settings):
    print("| field (3 pairs, 256 x 256 px) | RMS gradient | chutelab RMS px | off > 1 px | "
          "replaced | openpiv-python RMS px | off > 1 px | pairs where chutelab's RMS is lower |\n"
          "|---|---|---|---|---|---|---|---|")
    cases = [("mild", 1.5, 0.08), ("DNS-like", 1.5, 0.15), ("strong", 2.0, 0.20),
             ("strongest", 2.0, 0.25)]
    for c, (name, rms_disp, rms_grad) in enumerate(cases):
        ours, flags, theirs = [], [], []
        for seed in range(3):
            u, v = turbulent_field(200 + 10 * c + seed, rms_disp, rms_grad)
            a, b = turbulent_pair(300 + 10 * c + seed, u, v)
            stem = f"turb{c}{seed}"
            write_tiff(out / f"{stem}_a.tif", a)
            write_tiff(out / f"{stem}_b.tif", b)
            subprocess.run([chutelab, "-q", "piv", str(out / f"{stem}_a.tif"),
                            str(out / f"{stem}_b.tif"), "--out", str(out / f"{stem}.h5"),
                            "--csv", str(out / f"{stem}.csv"), "--threads", "1"] + settings,
                           check=True)
            e, f = turbulent_errors(out / f"{stem}.csv", u, v)
            ours.append(e)
            flags.append(f)
            if peer:
                run_openpiv(peer, out, stem)
                theirs.append(turbulent_errors(out / f"OpenPIV_results_16_{stem}" /
                                               "field_A0000.txt", u, v, peer=True)[0])
        stat = lambda es: (np.sqrt((np.concatenate(es) ** 2).sum(axis=1).mean()),
                           100 * np.mean(np.hypot(*np.concatenate(es).T) > 1.0))
        o = stat(ours)
        replaced = 100 * np.mean(np.concatenate(flags) == 1)
        t = f"{stat(theirs)[0]:.4f} | {stat(theirs)[1]:.2f} %" if peer else " | "
        lower = (f"{sum(stat([a])[0] < stat([b])[0] for a, b in zip(ours, theirs))} of "
                 f"{len(ours)}" if peer else "")
        print(f"| {name} | {rms_grad} | {o[0]:.4f} | {o[1]:.2f} % | {replaced:.1f} % | {t} | "
              f"{lower} |")


def main():
    chutelab, out = sys.argv[1], Path(sys.argv[2])
    out.mkdir(parents=True, exist_ok=True)
    if len(sys.argv) > 3 and sys.argv[3] == "turbulent":
        peer = sys.argv[4] if len(sys.argv) > 4 and sys.argv[4] else None
        turbulent_main(chutelab, out, peer, sys.argv[5].split() if len(sys.argv) > 5 else [])
        return
    if len(sys.argv) > 3 and sys.argv[3] == "jpeg":
        jpeg_main(chutelab, out)
        return
    if len(sys.argv) > 3 and sys.argv[3] == "large":
        large_main(chutelab, out, sys.argv[4] if len(sys.argv) > 4 else None)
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
            stem = f"ind{k:02d}"
            run_openpiv(peer, out, stem, pa.name, pb.name)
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
