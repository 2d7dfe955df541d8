#!/usr/bin/python3
"""Scores bench/ptv/beads_paper.sh's outputs against the truth (issue 29's bounds).

    beads_paper_score.py DIR
    beads_paper_score.py --rates SCRATCH [PRODUCTS]   data_samples/paper/make_beads's four rates
                                                      (SCRATCH/rpmN/beads/, PRODUCTS/rpmN/bed_beads.h5;
                                                      PRODUCTS defaults to data_samples/paper)

3-D points (tracks_<mode>.h5 particles/) against render/beads/truth_tracks.csv: of the tracers
whose disc is at least half visible in two or more cameras, the share found within d/2, ghosts
(points within d/2 of no tracer), centre RMS and the bias along the bed normal (plate Z = chute
y). Bed height (bed_<mode>.h5 profile) against the DEM's fields/bed_height of run.h5 averaged
over the same 0.1 s, in the same centreline band, over the station. Prints Markdown.
"""
import sys

import h5py
import numpy as np

D = 3e-3


def points(path):
    with h5py.File(path, "r") as f:
        p = f["particles"]
        return np.asarray(p["frame"]), np.stack([p["X"], p["Y"], p["Z"]], axis=1)


def score_points(directory, mode, truth, tracks=None):
    frame, world = points(tracks or f"{directory}/tracks_{mode}.h5")
    shares = truth[:, 6:9]
    selected = truth[(shares >= 0.5).sum(axis=1) >= 2]
    errors = []
    for row in selected:
        here = world[frame == int(row[1])]
        if len(here) == 0:
            continue
        distance = np.linalg.norm(here - row[2:5], axis=1)
        k = np.argmin(distance)
        if distance[k] <= 0.5 * D:
            errors.append(here[k] - row[2:5])
    ghosts = 0
    for f in np.unique(frame):
        tracers = truth[truth[:, 1] == f][:, 2:5]
        for p in world[frame == f]:
            if len(tracers) == 0 or np.min(np.linalg.norm(tracers - p, axis=1)) > 0.5 * D:
                ghosts += 1
    errors = np.array(errors)
    rms = np.sqrt(np.mean(np.sum(errors**2, axis=1)))
    return {
        "truth": len(selected),
        "found": len(errors),
        "points": len(world),
        "ghosts": ghosts,
        "rms_d": rms / D,
        "bias_normal_d": np.mean(errors[:, 2]) / D,
    }


def score_bed(directory, mode, bed=None):
    with h5py.File(bed or f"{directory}/bed_{mode}.h5", "r") as f:
        z = np.asarray(f["z"])
        profile = np.asarray(f["profile"])
        valid = np.asarray(f["profile_valid"]).astype(bool)
        centre, width = f.attrs["band_centre_m"], f.attrs["band_width_m"]
    with h5py.File(f"{directory}/run.h5", "r") as f:
        fz, fx = np.asarray(f["fields/z"]), np.asarray(f["fields/x"])
        height = np.asarray(f["fields/bed_height"])
        ok = np.asarray(f["fields/bed_height_valid"]).astype(bool)
    band = np.abs(fx - centre) <= 0.5 * width
    dem = np.array([np.mean(height[i, band & ok[i]]) if np.any(band & ok[i]) else np.nan
                    for i in range(len(fz))])
    # The DEM's profile at the bed cells' z (linear), over the station where both are valid.
    at = np.interp(z, fz, dem)
    use = valid & np.isfinite(at)
    error = profile[use] - at[use]
    return {"cells": int(use.sum()), "mean_mm": 1e3 * np.mean(error),
            "rms_mm": 1e3 * np.sqrt(np.mean(error**2))}


def rates_main(scratch, products):
    print("| rpm | tracers (half seen by >= 2 cameras) | found | 3-D points | ghosts | RMS (d) | "
          "bias along the normal (d) | bed mean error (mm) | bed RMS (mm) | tracks |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for rpm in (0, 4, 8, 16):
        work, bed = f"{scratch}/rpm{rpm}/beads", f"{products}/rpm{rpm}/bed_beads.h5"
        try:
            truth = np.loadtxt(f"{work}/render/beads/truth_tracks.csv", delimiter=",", skiprows=1)
            p = score_points(work, None, truth, tracks=f"{work}/tracks.h5")
            b = score_bed(work, None, bed=bed)
        except OSError as error:
            print(f"| {rpm} | not made: {error} |")
            continue
        with h5py.File(bed, "r") as f:
            tracks = f.attrs["track_count"]
        print(f"| {rpm} | {p['truth']} | {p['found']} ({100 * p['found'] / p['truth']:.1f} %) | "
              f"{p['points']} | {p['ghosts']} ({100 * p['ghosts'] / max(p['points'], 1):.2f} %) | "
              f"{p['rms_d']:.4f} | {p['bias_normal_d']:+.4f} | {b['mean_mm']:+.3f} | "
              f"{b['rms_mm']:.3f} | {tracks} |")


def main():
    if sys.argv[1] == "--rates":
        here = __file__.rsplit("/", 3)[0]
        rates_main(sys.argv[2], sys.argv[3] if len(sys.argv) > 3 else f"{here}/data_samples/paper")
        return
    directory = sys.argv[1]
    truth = np.loadtxt(f"{directory}/render/beads/truth_tracks.csv", delimiter=",", skiprows=1)
    print("| centres | tracers (half seen by >= 2 cameras) | found | 3-D points | ghosts | "
          "RMS (d) | bias along the normal (d) | bed mean error (mm) | bed RMS (mm) | cells |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for mode, label in (("sphere", "sphere fit (outlines)"), ("blob", "blob centroids")):
        p = score_points(directory, mode, truth)
        b = score_bed(directory, mode)
        print(f"| {label} | {p['truth']} | {p['found']} ({100 * p['found'] / p['truth']:.1f} %) | "
              f"{p['points']} | {p['ghosts']} ({100 * p['ghosts'] / max(p['points'], 1):.2f} %) | "
              f"{p['rms_d']:.4f} | {p['bias_normal_d']:+.4f} | {b['mean_mm']:+.3f} | "
              f"{b['rms_mm']:.3f} | {b['cells']} |")


if __name__ == "__main__":
    main()
