#!/usr/bin/env python3
"""Compares the chain's products (scripts/run_chain) with the truth that data_samples/ carries.

Usage: demo_summary.py SAMPLES_DIR OUT_DIR [--check]

The samples are a DEM run rendered by `chutelab render dem` (data_samples/make), so the truth
is the DEM itself: the visible beads' velocities on the PIV grid (piv/truth.csv), the tracer
states (ptv/truth_tracks.csv, plate frame) and the DEM bed height (ptv/truth_bed_height.csv,
chute frame). With --check, exits 1 unless every figure is within BOUNDS (the end-to-end test
e2e_sample_chain runs it so).
"""
import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np


# Bounds of issue 7. Measured on the bundled set (data_samples/make, 16 rpm): calibration RMS
# 0.009 px (max over 3 cameras); PIV RMS 1.4 % and bias 0.6 % of the mean DEM speed (1.22 m/s);
# PTV yield 95 %, 0 ghosts, 3 um RMS, completeness 92 %; bed height vs the true tracks' bed
# height 0.13 cells. The bounds leave margin for noise seeds and DEM changes.
BOUNDS = {
    "calibration_rms_px": ("<=", 0.1),
    "piv_rms_fraction": ("<=", 0.03),      # RMS |PIV - DEM| / mean DEM speed
    "piv_bias_fraction": ("<=", 0.015),     # |mean(PIV - DEM)| / mean DEM speed
    "ptv_yield": (">=", 0.90),             # in-volume true positions recovered
    "ptv_ghosts": ("<=", 0.05),            # measured points with no true tracer near
    "ptv_rms_um": ("<=", 20.0),            # position error of the recovered points
    "ptv_completeness": (">=", 0.80),       # mean share of a true track in one measured track
    "bed_chain_max_error_cells": ("<=", 1.0),  # max |bed - bed of the true tracks| / cell
    # The bound against the DEM's own bed height (fields/bed_height, the half-maximum of
    # the solid fraction): the samples' bedheight config uses the solid_fraction estimator, the
    # same definition applied to the tracks (the density estimators sit a bead radius lower).
    "bed_dem_max_error_cells": ("<=", 1.0),
    # Coloured tracer beads (issue 29), the tracers at least half seen by two or more cameras.
    # Measured on the bundled 10 frames: 96.0 % found, 1.7 % ghosts, centre RMS 0.008 d, bias
    # along the bed normal -0.001 d (d = 3 mm).
    "beads_found": (">=", 0.90),
    "beads_ghosts": ("<=", 0.05),
    "beads_rms_d": ("<=", 0.05),
    "beads_abs_bias_d": ("<=", 0.02),
}
MATCH_M = 0.5e-3  # a measured point within 0.5 mm of a true tracer position is that tracer
measured = {}


def load_csv(path):
    return np.genfromtxt(path, delimiter=",", names=True)


def read_yaml_scalars(path):
    """The flat `key: value` and `key: [a, b, c]` lines of geometry.yaml (no PyYAML needed)."""
    values, parent = {}, None
    for line in Path(path).read_text().splitlines():
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        key, _, rest = line.partition(":")
        rest = rest.split("#")[0].strip()
        name = key.strip()
        if line.startswith("  ") and parent:
            name = parent + "." + name
        elif not rest:
            parent = name
            continue
        else:
            parent = None
        if rest.startswith("["):
            values[name] = [float(v) for v in rest.strip("[]").split(",") if v.strip()]
        else:
            try:
                values[name] = float(rest)
            except ValueError:
                values[name] = rest
    return values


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
        rms = float(np.sqrt(np.mean(err**2)))
        measured["calibration_rms_px"] = max(measured.get("calibration_rms_px", 0), rms)
        lines.append(f"  cam{cam + 1}: {len(d)} visible dots (4 plate heights = the volume) reproject "
                     f"with RMS {rms:.4f} px, max {err.max():.4f} px against the true camera")
    return ["calibration (fitted model vs true camera):"] + lines


def ptv(samples, out):
    truth = load_csv(samples / "ptv" / "truth_tracks.csv")
    with h5py.File(out / "tracks.h5", "r") as f:
        frame = f["tracks/frame"][...]
        pos = np.column_stack([f["tracks/X"][...], f["tracks/Y"][...], f["tracks/Z"][...]])
        ids = f["tracks/id"][...]
    in_volume_total, found, errors, ghosts = 0, 0, [], 0
    # For completeness: per true tracer, the measured track id at each of its in-volume frames.
    assigned = {}
    for k in np.unique(truth["frame"]):
        t = truth[truth["frame"] == k]
        tp = np.column_stack([t["X"], t["Y"], t["Z"]])
        inside = t["in_volume"] == 1
        sel = frame == k
        mp, mid = pos[sel], ids[sel]
        in_volume_total += int(inside.sum())
        if len(mp) == 0:
            continue
        dist = np.linalg.norm(tp[:, None, :] - mp[None, :, :], axis=2)
        nearest = dist.argmin(axis=1)
        ok = dist[np.arange(len(tp)), nearest] < MATCH_M
        found += int((ok & inside).sum())
        errors.extend(dist[np.arange(len(tp)), nearest][ok & inside])
        ghosts += int((dist.min(axis=0) >= MATCH_M).sum())
        for i in np.nonzero(inside)[0]:
            assigned.setdefault(int(t["id"][i]), []).append(int(mid[nearest[i]]) if ok[i] else -1)
    tracked = len(pos)
    completeness = []
    for seq in assigned.values():
        if len(seq) < 10:  # tracers that only graze the volume say little about tracking
            continue
        best, run, prev = 0, 0, None
        for m in seq:
            run = run + 1 if (m >= 0 and m == prev) else (1 if m >= 0 else 0)
            prev = m
            best = max(best, run)
        completeness.append(best / len(seq))
    rms_um = 1e6 * float(np.sqrt(np.mean(np.square(errors)))) if errors else float("inf")
    measured["ptv_yield"] = found / max(in_volume_total, 1)
    measured["ptv_ghosts"] = ghosts / max(tracked, 1)
    measured["ptv_rms_um"] = rms_um
    measured["ptv_completeness"] = float(np.mean(completeness)) if completeness else 0.0
    return ["3D-PTV vs the DEM tracer tracks (plate frame; matched within 0.5 mm):",
            f"  {len(np.unique(ids))} measured tracks, {tracked} points; yield {found}/{in_volume_total} "
            f"in-volume true positions ({100.0 * measured['ptv_yield']:.1f} %), ghosts {ghosts} "
            f"({100.0 * measured['ptv_ghosts']:.2f} %), RMS position error {rms_um:.1f} um",
            f"  completeness: a true track (>= 10 in-volume frames, {len(completeness)} of them) lies "
            f"{100.0 * measured['ptv_completeness']:.1f} % in one measured track on average"]


def bead_scores(truth, frame, pos, diameter):
    """3-D sphere centres (frame, plate-frame position) against render dem's truth_tracks.csv rows
    (id, frame, X, Y, Z, time, share_<camera> x 3): of the tracers at least half seen by two or
    more cameras, those with a point within d/2; ghosts, points within d/2 of no tracer; the
    centre RMS and the bias along the bed normal (plate Z) in diameters. bench/ptv uses it too."""
    seen = truth[(truth[:, 6:9] >= 0.5).sum(axis=1) >= 2]
    errors, ghosts = [], 0
    for row in seen:
        here = pos[frame == int(row[1])]
        if len(here):
            distance = np.linalg.norm(here - row[2:5], axis=1)
            if distance.min() <= 0.5 * diameter:
                errors.append(here[distance.argmin()] - row[2:5])
    for k in np.unique(frame):
        tracers = truth[truth[:, 1] == k][:, 2:5]
        for q in pos[frame == k]:
            if len(tracers) == 0 or np.linalg.norm(tracers - q, axis=1).min() > 0.5 * diameter:
                ghosts += 1
    errors = np.array(errors).reshape(-1, 3)
    if len(errors) == 0:
        raise RuntimeError("no tracer bead found")
    return {"truth": len(seen), "found": len(errors), "points": len(pos), "ghosts": ghosts,
            "rms_d": float(np.sqrt(np.mean(np.sum(errors**2, axis=1)))) / diameter,
            "bias_normal_d": float(np.mean(errors[:, 2])) / diameter}


def beads(samples, out):
    """Sphere centres of the coloured-bead recording against the DEM's tracers."""
    diameter = read_yaml_scalars(samples / "beads" / "sequence.yaml")["bead_diameter_m"]
    truth = np.loadtxt(samples / "beads" / "truth_tracks.csv", delimiter=",", skiprows=1, ndmin=2)
    with h5py.File(out / "tracks_beads.h5", "r") as f:
        p = f["particles"]
        frame = p["frame"][...]
        pos = np.column_stack([p["X"][...], p["Y"][...], p["Z"][...]])
    s = bead_scores(truth, frame, pos, diameter)
    measured["beads_found"] = s["found"] / max(s["truth"], 1)
    measured["beads_ghosts"] = s["ghosts"] / max(s["points"], 1)
    measured["beads_rms_d"] = s["rms_d"]
    measured["beads_abs_bias_d"] = abs(s["bias_normal_d"])
    return ["3D-PTV of the coloured tracer beads vs the DEM's tracers (plate frame; d = "
            f"{1e3 * diameter:.1f} mm, matched within d/2):",
            f"  {s['found']}/{s['truth']} tracer images at least half seen by two or more cameras "
            f"found ({100 * measured['beads_found']:.1f} %), {s['points']} points, ghosts "
            f"{s['ghosts']} ({100 * measured['beads_ghosts']:.2f} %), centre RMS "
            f"{s['rms_d']:.4f} d, bias along the bed normal {s['bias_normal_d']:+.4f} d"]


def piv(samples, out):
    geometry = read_yaml_scalars(samples / "piv" / "geometry.yaml")
    block = "chute_from_image" if "chute_from_image.z" in geometry else "image_to_chute"  # old name
    dt, (a, b, _), (d, e, _) = geometry["dt_s"], geometry[block + ".z"], geometry[block + ".x"]
    truth = load_csv(samples / "piv" / "truth.csv")
    with h5py.File(out / "piv.h5", "r") as f:
        x, y = f["x"][...], f["y"][...]
        u, v = f["mean/u"][...], f["mean/v"][...]
        count = f["count"][...] if "count" in f else np.ones_like(u)
    window = 16.0  # the last pass of the paper's scheme, as the truth grid
    pairs = len(geometry.get("snapshot_times_s", [1]))
    key = {(round(tx, 3), round(ty, 3)): i for i, (tx, ty) in enumerate(zip(truth["x"], truth["y"]))}
    dz, dx, speed, dpx = [], [], [], []
    for j, yy in enumerate(y):
        for i, xx in enumerate(x):
            k = key.get((round(float(xx), 3), round(float(yy), 3)))
            if k is None or not np.isfinite(u[j, i]) or count[j, i] == 0:
                continue
            # Windows fully covered by beads in every pair (no wall or gaps in the window).
            if truth["weight"][k] < 0.8 * window * window * pairs:
                continue
            if i in (0, len(x) - 1) or j in (0, len(y) - 1):
                continue
            vz = (a * u[j, i] + b * v[j, i]) / dt
            vx = (d * u[j, i] + e * v[j, i]) / dt
            dz.append(vz - truth["v_z"][k])
            dx.append(vx - truth["v_x"][k])
            speed.append(np.hypot(truth["v_z"][k], truth["v_x"][k]))
            dpx.append(np.hypot(u[j, i] - truth["u"][k], v[j, i] - truth["v"][k]))
    dz, dx, speed = np.array(dz), np.array(dx), np.array(speed)
    if len(dz) == 0:
        raise RuntimeError("no PIV node with truth")
    rms = float(np.sqrt(np.mean(dz**2 + dx**2)))
    bias = float(np.hypot(dz.mean(), dx.mean()))
    mean_speed = float(speed.mean())
    measured["piv_rms_fraction"] = rms / mean_speed
    measured["piv_bias_fraction"] = bias / mean_speed
    return ["PIV (time-averaged) vs the DEM velocity of the visible surface beads on the PIV grid:",
            f"  {len(dz)} nodes (fully bead-covered, border excluded), mean DEM speed {mean_speed:.3f} m/s",
            f"  RMS error {rms:.4f} m/s ({100 * rms / mean_speed:.2f} % of the mean speed; "
            f"{np.sqrt(np.mean(np.square(dpx))):.3f} px per pair), bias v_z {dz.mean():+.4f} m/s, "
            f"v_x {dx.mean():+.4f} m/s ({100 * bias / mean_speed:.2f} %)"]


def bed_profile(path):
    with h5py.File(path, "r") as f:
        return (f["z"][...], f["y"][...], f["profile"][...], f["profile_valid"][...].astype(bool),
                float(f.attrs["band_centre_m"]), float(f.attrs["band_width_m"]))


def true_track_bed(samples, out, chutelab):
    """The bed-height step run on the DEM's own tracer tracks (in-volume samples, split at gaps):
    what the chain would give with a perfect PTV, same estimator, same grid."""
    t = load_csv(samples / "ptv" / "truth_tracks.csv")
    t = t[t["in_volume"] == 1]
    t = t[np.lexsort((t["frame"], t["id"]))]
    new_id = np.zeros(len(t), dtype=np.int64)
    segment = 0
    for i in range(len(t)):
        if i == 0 or t["id"][i] != t["id"][i - 1] or t["frame"][i] != t["frame"][i - 1] + 1:
            segment += 1
        new_id[i] = segment
    path = out / "truth_tracks.h5"
    with h5py.File(path, "w") as f:
        f["tracks/id"] = new_id
        f["tracks/frame"] = t["frame"].astype(np.int64)
        for k in "XYZ":
            f[f"tracks/{k}"] = t[k].astype(np.float64)
    subprocess.run([chutelab, "-q", "bedheight", "--config", str(samples / "configs" / "bedheight.yaml"),
                    "--tracks", str(path), "--out", str(out / "bed_truth_tracks.h5")], check=True)
    return bed_profile(out / "bed_truth_tracks.h5")


def bed(samples, out, chutelab):
    z, ycell, profile, valid, band_centre, band_width = bed_profile(out / "bed.h5")
    cell_height = float(ycell[1] - ycell[0])
    # 1. Against the same estimator on the DEM's true tracer tracks: the measurement chain.
    _, _, tprofile_tracks, tvalid, _, _ = true_track_bed(samples, out, chutelab)
    both = valid & tvalid
    chain_err = profile[both] - tprofile_tracks[both]
    # 2. Against the DEM's own bed height (fields/bed_height: half-max of the solid fraction,
    # spheres' volume spread over their height), centreline band.
    truth = load_csv(samples / "ptv" / "truth_bed_height.csv")
    tz = np.unique(truth["z"])
    tprofile = []
    for zz in tz:
        rows = truth[(truth["z"] == zz) & (np.abs(truth["x"] - band_centre) <= band_width / 2 + 1e-12)
                     & (truth["valid"] == 1)]
        tprofile.append(rows["height"].mean() if len(rows) else np.nan)
    dem_err = profile[valid] - np.interp(z[valid], tz, np.array(tprofile))
    if len(chain_err) == 0 or len(dem_err) == 0:
        raise RuntimeError("no valid bed-height cell")
    worst_chain = float(np.max(np.abs(chain_err)))
    worst_dem = float(np.max(np.abs(dem_err)))
    measured["bed_chain_max_error_cells"] = worst_chain / cell_height
    measured["bed_dem_max_error_cells"] = worst_dem / cell_height
    return ["bed height from the measured tracks (chute frame), centreline band, "
            f"cell height {1e3 * cell_height:.2f} mm:",
            f"  vs the same step on the DEM's true tracer tracks: {both.sum()} z cells, "
            f"mean {1e3 * chain_err.mean():+.2f} mm, max |error| {1e3 * worst_chain:.2f} mm "
            f"= {worst_chain / cell_height:.2f} cells",
            f"  vs the DEM bed height (fields/bed_height): {valid.sum()}/{len(z)} z cells over "
            f"z = [{z[0]:.3f}, {z[-1]:.3f}] m, mean {1e3 * dem_err.mean():+.2f} mm, max |error| "
            f"{1e3 * worst_dem:.2f} mm = {worst_dem / cell_height:.2f} cells"]


def dem(out):
    with h5py.File(out / "dem.h5", "r") as f:
        snaps = sorted(f["snapshots"].keys()) if "snapshots" in f else []
        lines = ["DEM (the sample scene, simulated):", f"  {len(snaps)} snapshots"]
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
                 lambda: beads(samples, out), lambda: bed(samples, out, chutelab), lambda: piv(samples, out), lambda: dem(out)):
        try:
            report += part()
        except Exception as error:  # a missing product should not hide the others
            report.append(f"  (could not compare: {error!r})")
    print("\n".join(report))
    if "--check" in sys.argv:
        failed = []
        for key, (op, bound) in BOUNDS.items():
            value = measured.get(key)
            ok = value is not None and (value <= bound if op == "<=" else value >= bound)
            print(f"check {key}: {value} {op} {bound}: {'ok' if ok else 'FAILED'}")
            if not ok:
                failed.append(key)
        sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
