#!/usr/bin/env python3
"""Issue 35's dense-where-they-are sequence rendered by a renderer of its own, for `chutelab ptv`
with its defaults: not synth's pixel-integrated Gaussians but 4 x 4 supersampled Gaussians whose
radius varies per particle (0.6-0.95 px), brightness falling off with depth across the volume
(a factor 2), photon shot noise, read noise 2 counts on a background of 10, 8-bit and clipped at
255. Unclipped (median true peak about 170 counts) and clipped (about 2 x full scale).

The cameras are the three of issue 35 (`ptv_issue_bench 30 800 2600 keep` leaves them and prints
the folder); their fitted models project the truth. Scored as the suite scores: a reconstructed
particle within 0.15 mm of a true one, nearest pairs first, each used once.

    independent_dense.py CHUTELAB CAMERA_FOLDER OUT [frames=30]
"""
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
from PIL import Image

LO = np.array([-0.020, 0.005, -0.013])
HI = np.array([0.020, 0.041, 0.013])
MATCH_M = 1.5e-4


def tracers(n, frames, seed):
    """Positions per frame: a shear along z (0 to 0.6 mm a frame across y) and a drift in x,
    periodic in the box (the calibrated volume)."""
    rng = np.random.default_rng(seed)
    start = LO + (HI - LO) * rng.random((n, 3))
    out = []
    for f in range(frames):
        p = start.copy()
        p[:, 2] += f * 6e-4 * (p[:, 1] - LO[1]) / (HI[1] - LO[1])
        p[:, 0] += f * 1e-4
        p = LO + np.mod(p - LO, HI - LO)  # a particle leaving the box comes back on the other side
        out.append(p)
    return out


def render(camera, points, sigma, brightness, peak, seed):
    w, h = camera.image_size
    rng = np.random.default_rng(seed)
    px = camera.project(points)
    image = np.zeros((h, w))
    sub = (np.arange(4) + 0.5) / 4 - 0.5
    for (x, y), s, b in zip(px, sigma, brightness):
        if not (3 <= x < w - 3 and 3 <= y < h - 3):
            continue
        c0, r0 = int(round(x)) - 3, int(round(y)) - 3
        cols = c0 + np.arange(7)
        rows = r0 + np.arange(7)
        gx = np.exp(-((cols[:, None] + sub[None, :] - x) ** 2) / (2 * s * s)).mean(axis=1)
        gy = np.exp(-((rows[:, None] + sub[None, :] - y) ** 2) / (2 * s * s)).mean(axis=1)
        image[r0:r0 + 7, c0:c0 + 7] += peak * b * np.outer(gy, gx)
    image = rng.poisson(image) + 10 + rng.normal(0, 2, image.shape)
    return np.clip(np.round(image), 0, 255).astype(np.uint8)


def score(truth, path):
    with h5py.File(path, "r") as f:
        frame = f["particles/frame"][()]
        xyz = np.stack([f["particles/X"][()], f["particles/Y"][()], f["particles/Z"][()]], 1)
        cams = f["particles/cameras"][()]
    good = found = total = 0
    ghost_pairs = ghost_triplets = 0
    for k, now in enumerate(truth):
        ours = xyz[frame == k]
        seen = cams[frame == k]
        found += len(ours)
        total += len(now)
        if len(ours) == 0:
            continue
        d = np.linalg.norm(ours[:, None, :] - now[None, :, :], axis=2)
        i, j = np.nonzero(d < MATCH_M)
        order = np.argsort(d[i, j])
        used_i, used_j = set(), set()
        for m in order:
            if i[m] in used_i or j[m] in used_j:
                continue
            used_i.add(i[m])
            used_j.add(j[m])
            good += 1
        for q in range(len(ours)):
            if q not in used_i:
                ghost_pairs += seen[q] == 2
                ghost_triplets += seen[q] == 3
    print(f"  ghosts: {ghost_triplets} triplets, {ghost_pairs} pairs")
    return good / total, 1 - good / max(found, 1)


def main():
    chutelab, cameras, out = sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3])
    frames = int(sys.argv[4]) if len(sys.argv) > 4 else 30
    sys.path.insert(0, str(Path(chutelab).resolve().parent.parent / "python"))
    import chutelab as cl

    rig = [cl.Camera.load(str(cameras / f"cam{c}.yaml")) for c in (1, 2, 3)]
    truth = tracers(800, frames, 35)
    rng = np.random.default_rng(1)
    sigma = rng.uniform(0.6, 0.95, 800)
    print("| peaks | yield | ghosts |\n|---|---|---|")
    for name, peak in (("median true peak ~170 counts", 240), ("~2 x full scale, clipped", 560)):
        run = out / name.split()[0]
        for c, camera in enumerate(rig):
            (run / f"cam{c + 1}").mkdir(parents=True, exist_ok=True)
            for k, points in enumerate(truth):
                depth = (points[:, 2] - LO[2]) / (HI[2] - LO[2])
                brightness = np.exp(-0.7 * depth) * rng.uniform(0.7, 1.0, 800)
                image = render(camera, points, sigma, brightness, peak, 100 * c + k)
                Image.fromarray(image).save(run / f"cam{c + 1}" / f"{k:05d}.tif")
        args = [chutelab, "ptv", "--out", str(run / "tracks.h5")]
        for c in (1, 2, 3):
            args += ["--camera", str(cameras / f"cam{c}.yaml")]
        for c in (1, 2, 3):
            args += ["--frames", str(run / f"cam{c}" / "%05d.tif")]
        log = subprocess.run(args, check=True, capture_output=True, text=True).stderr
        for line in log.splitlines():
            if "measured" in line or "ipr_passes" in line:
                print("  " + line.split("ptv: ", 1)[-1])
        yield_, ghosts = score(truth, run / "tracks.h5")
        print(f"| {name} | {yield_:.4f} | {100 * ghosts:.2f} % |")


if __name__ == "__main__":
    main()
