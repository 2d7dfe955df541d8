#!/usr/bin/env python3
"""Compares the demo's products with the truth that data_samples/ carries.

Usage: demo_summary.py SAMPLES_DIR OUT_DIR [--check]

With --check, exits 1 unless every comparison is within the bounds below (the end-to-end
test runs it so).
"""
import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np


# Bounds the synthetic truth allows (issue 7): the fitted cameras reproduce the true ones within
# 0.1 px inside the volume; PIV on 6 px beads within 0.03 px RMS (as the PIV tests); PTV at
# ~0.004 particles per pixel recovers >= 90 % of the true positions with <= 5 % unmatched.
BOUNDS = {"calibration_rms_px": 0.1, "piv_rms_px": 0.03, "ptv_recovered": 0.90,
          "ptv_unmatched": 0.05}
measured = {}


def load_csv(path):
    return np.genfromtxt(path, delimiter=",", names=True)


def calibration(samples, out, chutelab):
    dots = load_csv(samples / "plates" / "truth_dots.csv")
    lines = []
    for cam in range(3):
        d = dots[(dots["camera"] == cam) & (dots["visible"] == 1)]
        world = out / f"cam{cam + 1}_truth_world.txt"
        np.savetxt(world, np.column_stack([d["X"], d["Y"], d["Z"]]))
        projected = out / f"cam{cam + 1}_truth_projected.txt"
        subprocess.run([chutelab, "-q", "camera", "project", "--camera", str(out / f"cam{cam + 1}.yaml"),
                        "--points", str(world), "--out", str(projected)], check=True)
        xy = np.loadtxt(projected, delimiter=None, comments="#", ndmin=2)[:, :2]
        err = np.hypot(xy[:, 0] - d["x"], xy[:, 1] - d["y"])
        measured["calibration_rms_px"] = max(measured.get("calibration_rms_px", 0),
                                             float(np.sqrt(np.mean(err**2))))
        lines.append(f"  cam{cam + 1}: {len(d)} visible dots reproject with RMS {np.sqrt(np.mean(err**2)):.4f} px, "
                     f"max {err.max():.4f} px against the true camera")
    return ["calibration (fitted model vs true camera, at the plate dots):"] + lines


def ptv(samples, out):
    truth = load_csv(samples / "ptv" / "truth_tracks.csv")
    with h5py.File(out / "tracks.h5", "r") as f:
        frame = f["tracks/frame"][...]
        pos = np.column_stack([f["tracks/X"][...], f["tracks/Y"][...], f["tracks/Z"][...]])
        ids = f["tracks/id"][...]
    found, total, errors, ghosts = 0, 0, [], 0
    for k in np.unique(truth["frame"]):
        t = truth[truth["frame"] == k]
        tp = np.column_stack([t["X"], t["Y"], t["Z"]])
        mp = pos[frame == k]
        total += len(tp)
        if len(mp) == 0:
            continue
        dist = np.linalg.norm(tp[:, None, :] - mp[None, :, :], axis=2)
        nearest = dist.min(axis=1)
        ok = nearest < 0.5e-3
        found += ok.sum()
        errors.extend(nearest[ok])
        ghosts += (dist.min(axis=0) >= 0.5e-3).sum()
    tracked = len(pos)
    measured["ptv_recovered"] = found / max(total, 1)
    measured["ptv_unmatched"] = ghosts / max(tracked, 1)
    return ["3D-PTV (tracked points vs true tracer positions, matched within 0.5 mm):",
            f"  {len(np.unique(ids))} tracks, {tracked} points; {found}/{total} true positions recovered "
            f"({100.0 * found / max(total, 1):.1f} %), {ghosts} unmatched points "
            f"({100.0 * ghosts / max(tracked, 1):.1f} %), RMS position error {1e6 * np.sqrt(np.mean(np.square(errors))):.1f} um"]


def piv(samples, out):
    truth = load_csv(samples / "piv" / "truth.csv")
    with h5py.File(out / "piv.h5", "r") as f:
        x, y = f["x"][...], f["y"][...]
        u, v = f["mean/u"][...], f["mean/v"][...]
    # The truth is tabulated on a regular grid; interpolate it bilinearly at the PIV nodes.
    tx, ty = np.unique(truth["x"]), np.unique(truth["y"])
    tu = truth["u"].reshape(len(ty), len(tx))
    tv = truth["v"].reshape(len(ty), len(tx))

    def at(table, xx, yy):
        i = min(max(np.searchsorted(tx, xx) - 1, 0), len(tx) - 2)
        j = min(max(np.searchsorted(ty, yy) - 1, 0), len(ty) - 2)
        fx, fy = (xx - tx[i]) / (tx[i + 1] - tx[i]), (yy - ty[j]) / (ty[j + 1] - ty[j])
        return ((1 - fx) * (1 - fy) * table[j, i] + fx * (1 - fy) * table[j, i + 1] +
                (1 - fx) * fy * table[j + 1, i] + fx * fy * table[j + 1, i + 1])

    du, dv = [], []
    border = x[1] - x[0]  # one window step
    for j, yy in enumerate(y):
        for i, xx in enumerate(x):
            inside = x[0] + border <= xx <= x[-1] - border and y[0] + border <= yy <= y[-1] - border
            if inside and np.isfinite(u[j, i]):
                du.append(u[j, i] - at(tu, xx, yy))
                dv.append(v[j, i] - at(tv, xx, yy))
    du, dv = np.array(du), np.array(dv)
    rms = np.sqrt(np.mean(du**2 + dv**2))
    measured["piv_rms_px"] = float(rms)
    return ["PIV (time-averaged field vs the exact displacement, one-window border excluded):",
            f"  {len(du)} nodes: RMS error {rms:.4f} px, bias u {du.mean():+.4f} px, v {dv.mean():+.4f} px"]


def dem(out):
    with h5py.File(out / "dem.h5", "r") as f:
        snaps = sorted(f["snapshots"].keys()) if "snapshots" in f else []
        lines = ["DEM (small scene):", f"  {len(snaps)} snapshots"]
        if snaps:
            last = f["snapshots"][snaps[-1]]
            n = last["position"].shape[0]
            t = last.attrs.get("time", float("nan"))
            vz = last["velocity"][:, 2].mean() if n else float("nan")
            lines.append(f"  last at t = {float(t):.3f} s: {n} particles, mean v_z {vz:.3f} m/s")
    return lines


def main():
    samples, out = Path(sys.argv[1]), Path(sys.argv[2])
    chutelab = os.environ.get("CHUTELAB", str(Path("build/apps/chutelab").resolve()))
    report = []
    for part in (lambda: calibration(samples, out, chutelab), lambda: ptv(samples, out),
                 lambda: piv(samples, out), lambda: dem(out)):
        try:
            report += part()
        except Exception as error:  # a missing product should not hide the others
            report.append(f"  (could not compare: {error})")
    print("\n".join(report))
    if "--check" in sys.argv:
        failed = []
        for key, bound in BOUNDS.items():
            value = measured.get(key)
            lower_is_better = key != "ptv_recovered"
            ok = value is not None and (value <= bound if lower_is_better else value >= bound)
            print(f"check {key}: {value} {'<=' if lower_is_better else '>='} {bound}: {'ok' if ok else 'FAILED'}")
            if not ok:
                failed.append(key)
        sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
