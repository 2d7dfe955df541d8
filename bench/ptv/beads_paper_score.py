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
over the same window, in the same centreline band (the columns whose centres lie in it, on both
sides, as `compare` takes them), over the station. Prints Markdown.
"""
import sys
from pathlib import Path

import h5py
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "scripts"))
import demo_summary  # noqa: E402  (the demo's bead scores: one definition of found and ghosts)

D = 3e-3


def points(path):
    with h5py.File(path, "r") as f:
        p = f["particles"]
        return np.asarray(p["frame"]), np.stack([p["X"], p["Y"], p["Z"]], axis=1)


def score_points(directory, mode, truth, tracks=None):
    frame, world = points(tracks or f"{directory}/tracks_{mode}.h5")
    return demo_summary.bead_scores(truth, frame, world, D)


def band_columns(x, centre, width):
    """core/columns.h BandColumns: the columns whose centres lie in the band, else the nearest."""
    distance = np.abs(np.asarray(x) - centre)
    inside = np.nonzero(distance <= width / 2 + 1e-12)[0]
    return inside if len(inside) else np.nonzero(distance <= distance.min() + 1e-12)[0]


def band_profile(x, height, valid, centre, width):
    columns = band_columns(x, centre, width)
    h = np.where(valid[:, columns], height[:, columns], np.nan)
    n = np.sum(np.isfinite(h), axis=1)
    return np.where(n > 0, np.nansum(np.nan_to_num(h), axis=1) / np.maximum(n, 1), np.nan)


def score_bed(directory, mode, bed=None):
    """The bed product's band profile against the DEM's, the same columns on both sides (as
    `compare` takes them)."""
    with h5py.File(bed or f"{directory}/bed_{mode}.h5", "r") as f:
        z, x = np.asarray(f["z"]), np.asarray(f["x"])
        height = np.asarray(f["height"])
        valid = np.asarray(f["valid"]).astype(bool) & np.isfinite(height)
        centre, width = f.attrs["band_centre_m"], f.attrs["band_width_m"]
    with h5py.File(f"{directory}/run.h5", "r") as f:
        fz, fx = np.asarray(f["fields/z"]), np.asarray(f["fields/x"])
        dem_height = np.asarray(f["fields/bed_height"])
        ok = np.asarray(f["fields/bed_height_valid"]).astype(bool)
    profile = band_profile(x, height, valid, centre, width)
    dem = band_profile(fx, dem_height, ok, centre, width)
    # The DEM's profile at the bed cells' z (linear), over the station where both are valid.
    at = np.interp(z, fz, dem)
    use = np.isfinite(profile) & np.isfinite(at)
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
        root = Path(__file__).resolve().parents[2]
        rates_main(sys.argv[2], sys.argv[3] if len(sys.argv) > 3 else f"{root}/data_samples/paper")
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
