#!/usr/bin/env python3
"""What clipped particle tops cost a deformed-window correlation, and what would recover it.

    bench/piv/clipped_tops_budget.py

Issue 34, item 1. The pairs of `independent_check.py clipped` (its renderer, 256 x 256 px, the
brightest particle's peak at 3 x full scale; 8 uniform shifts of the sweep, no noise) are deformed
symmetrically by the exact displacement (B-splines of order 5, mirrored edges) and correlated in
16 px windows (step 8, mean removed, 3-point Gaussian peak fit): the residual displacement each
window reports is the error that a converged iteration keeps. Each row changes one thing in what
is interpolated:

- unclipped: the same particles quantised without a full scale;
- clipped: the recorded images as they are (what `chutelab piv` interpolates);
- exact tops, clipped after: the clipped pixels given their true (unclipped) values, the deformed
  images clipped at full scale again, as the camera would have recorded them;
- exact tops: the same without the second clip (a perfect restoration of the tops);
- exact tops x (1 + e N): a restoration with a relative error of RMS e at the clipped pixels;
- Gaussian tops: each clipped region raised to the log-quadratic fitted to the unclipped pixels
  within 2 px of it (weighted by intensity squared; kept flat where the fit has no peak);
- clipped, Gaussian low-pass of sigma px before the deformation.

Prints the RMS residual and the largest mean residual (bias) of one shift, per row.
"""
import sys
from pathlib import Path

import numpy as np
from scipy import ndimage

sys.path.insert(0, str(Path(__file__).resolve().parent))
import independent_check as ic  # noqa: E402

FULL = 255.0
ORDER = 5


def pair_float(u, v, seed, full_scales):
    """independent_check.pair's images before rounding and clipping."""
    rng = np.random.default_rng(seed)
    margin = 12.0
    n = rng.poisson(ic.PPP * (ic.SIZE + 2 * margin) ** 2)
    a = rng.uniform(-margin, ic.SIZE + margin, size=(n, 2))
    peaks = np.exp(-2 * rng.uniform(-1, 1, size=n) ** 2)
    scale = full_scales * FULL / ic.render(np.array([[5.0, 5.0]]), np.array([1.0]), 11).max()
    return (ic.render(a, peaks, ic.SIZE) * scale,
            ic.render(a + np.array([u, v]), peaks, ic.SIZE) * scale)


def gaussian_tops(image):
    out = image.copy()
    labels, _ = ndimage.label(image >= FULL, structure=np.ones((3, 3)))
    raised = 0
    for k, box in enumerate(ndimage.find_objects(labels), start=1):
        r0, c0 = max(0, box[0].start - 2), max(0, box[1].start - 2)
        r1, c1 = min(image.shape[0], box[0].stop + 2), min(image.shape[1], box[1].stop + 2)
        sub, top = image[r0:r1, c0:c1], labels[r0:r1, c0:c1] == k
        if top.sum() > 400:
            continue
        flank = ndimage.binary_dilation(top, np.ones((5, 5))) & (sub < FULL) & (sub >= FULL / 4)
        tr, tc = np.nonzero(top)
        fr, fc = np.nonzero(flank)
        if len(fr) < 8:
            continue
        basis = lambda x, y: np.stack([np.ones_like(x), x, y, x * x, x * y, y * y], axis=1)
        w = sub[flank]
        p = np.linalg.lstsq(basis(fc - tc.mean(), fr - tr.mean()) * w[:, None],
                            np.log(w) * w, rcond=None)[0]
        if not (p[3] < 0 and p[5] < 0 and 4 * p[3] * p[5] > p[4] ** 2):
            continue
        value = np.exp(basis(tc - tc.mean(), tr - tr.mean()) @ p)
        out[r0 + tr, c0 + tc] = np.clip(value, FULL, 16 * FULL)
        raised += 1
    return out, raised


def residuals(a, b, u, v, clip_after=False):
    h, w = a.shape
    yy, xx = np.mgrid[0:h, 0:w].astype(float)
    deform = lambda image, s: ndimage.map_coordinates(
        ndimage.spline_filter(image, order=ORDER, mode="mirror"), [yy + s * v, xx + s * u],
        order=ORDER, prefilter=False, mode="mirror")
    da, db = deform(a, -0.5), deform(b, 0.5)
    if clip_after:
        da, db = np.minimum(da, FULL), np.minimum(db, FULL)
    fit = lambda l, c, r: (np.log(l) - np.log(r)) / (2 * (np.log(l) + np.log(r) - 2 * np.log(c)))
    out = []
    for r in range(24, h - 40, 8):
        for c in range(24, w - 40, 8):
            wa, wb = da[r:r + 16, c:c + 16], db[r:r + 16, c:c + 16]
            plane = np.fft.fftshift(np.real(np.fft.ifft2(
                np.conj(np.fft.fft2(wa - wa.mean())) * np.fft.fft2(wb - wb.mean()))))
            i, j = np.unravel_index(np.argmax(plane), plane.shape)
            p = np.maximum(plane, 1e-6)
            out.append((j - 8 + fit(p[i, j - 1], p[i, j], p[i, j + 1]),
                        i - 8 + fit(p[i - 1, j], p[i, j], p[i + 1, j])))
    return np.array(out)


def main():
    shifts = [(0.25 * k, -0.15 * k) for k in range(1, 9)]
    rng = np.random.default_rng(5)
    rows = {}
    clipped_px, raised_px = 0, 0
    for k, (u, v) in enumerate(shifts):
        a, b = pair_float(u, v, 41 + k, 3.0)
        qa, qb = np.round(a), np.round(b)  # quantised, no full scale
        ca, cb = np.minimum(qa, FULL), np.minimum(qb, FULL)
        exact = lambda q, c: np.where(c >= FULL, q, c)
        add = lambda name, e: rows.setdefault(name, []).append(e)
        add("unclipped", residuals(qa, qb, u, v))
        add("clipped", residuals(ca, cb, u, v))
        add("exact tops, clipped after", residuals(exact(qa, ca), exact(qb, cb), u, v, True))
        add("exact tops", residuals(exact(qa, ca), exact(qb, cb), u, v))
        for e in (0.02, 0.05, 0.1):
            noisy = lambda q, c: np.where(c >= FULL, q * (1 + e * rng.standard_normal(q.shape)), c)
            add(f"exact tops x (1 + {e} N)", residuals(noisy(qa, ca), noisy(qb, cb), u, v))
        (ga, _), (gb, _) = gaussian_tops(ca), gaussian_tops(cb)
        clipped_px += (ca >= FULL).sum()
        raised_px += (ga > FULL).sum()
        add("Gaussian tops", residuals(ga, gb, u, v))
        add("Gaussian tops, clipped after", residuals(ga, gb, u, v, True))
        for sigma in (0.7, 1.0, 1.4):
            blur = lambda image: ndimage.gaussian_filter(image, sigma)
            add(f"clipped, low-pass sigma {sigma} px", residuals(blur(ca), blur(cb), u, v))
    print(f"{100 * clipped_px / (2 * len(shifts) * ic.SIZE ** 2):.1f} % of the pixels clipped; "
          f"the Gaussian fit raised {raised_px} of {clipped_px}\n")
    print("| interpolated | RMS px | largest shift bias px |\n|---|---|---|")
    for name, errors in rows.items():
        rms = np.sqrt(np.mean([(e ** 2).sum(axis=1).mean() for e in errors]))
        bias = max(np.abs(e.mean(axis=0)).max() for e in errors)
        print(f"| {name} | {rms:.4f} | {bias:.4f} |")


if __name__ == "__main__":
    main()
