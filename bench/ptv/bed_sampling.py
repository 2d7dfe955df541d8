#!/usr/bin/python3
"""How much of the bead recordings' bed-height error is what the cameras see, and how much is
how few tracers a recording holds (issue 29).

A bead recording rendered with every bead a tracer (render_dem.beads.tracer_fraction: 1) gives,
for every bead and frame, the share of its disc each camera sees. From it:

  * the share of beads at least half seen by two or more cameras, by the depth of their centre
    under the DEM's surface (fields/bed_height of the same run), on the band and on the width;
  * `bedheight` (data_samples/paper/bedheight_beads.yaml, as bed_error_budget.py runs it) on
    every seen bead: the error the top-layer view alone makes, with no sampling noise;
  * the same on the 20 disjoint 5 % samples of the seen beads (id % 20 = k, the render's rule
    for 5 % tracers), over the whole recording and over each 200-frame window: their mean is the
    error of the view, their spread is what the number of tracers in a recording allows.

    PYTHONPATH=build/python bench/ptv/bed_sampling.py [--set KEY=VALUE ...] DIR [DIR ...]
    PYTHONPATH=build/python bench/ptv/bed_sampling.py --step [--set KEY=VALUE ...] DIR [DIR ...]

DIR holds run.h5 (a run with view frames) and all/render/beads/truth_tracks.csv (the every-bead
render of it). --set overrides a `bedheight:` key (estimator=top_centres, ...). --step prints,
for the top_centres estimator, the surface_step_d that makes the band's mean error zero on the
chain's tracks of the 5 % render (DIR/tracks.h5): the rig's step. Prints Markdown.
"""
import sys
from pathlib import Path

import h5py
import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bed_error_budget as budget  # noqa: E402  (the options, tracks and score of the product)

import chutelab  # noqa: E402

SAMPLES = 20       # 5 % samples: id % 20 = k
WINDOW = 200       # frames: issue 29's bound case (0.1 s at 2000 fps)
DEPTHS = np.array([-6, -4, -3, -2.5, -2, -1.5, -1, -0.5, 0, 0.5, 1, 2, 4])  # mm, centre - surface


OVERRIDES = {}  # --set KEY=VALUE


def options(**more):
    return {**budget.options(), **OVERRIDES, **more}


def band_error(work, tracks, **more):
    """Band mean error and RMS (mm) of `bedheight` on these tracks (NaN when no cell scores)."""
    return budget.band_errors(work, chutelab.bed_height(tracks, **options(**more)))[:2]


def error(work, points):
    """band_error on these seen-bead rows (id, frame, X, Y, Z, ...)."""
    if len(points) == 0:
        return np.nan, np.nan
    p = points[np.lexsort((points[:, 1], points[:, 0]))]
    # The seen beads are the window's points already (and carry no camera counts).
    return band_error(work, budget.tracks(p[:, 0], p[:, 1], p[:, 2:5]), top_min_cameras=0)


def step(work):
    """The surface_step_d that zeroes the chain's band mean error, by bisection (the window
    moves with the step, so the error is not linear in it)."""
    chain = chutelab.Tracks.load(f"{work}/tracks.h5")
    window = options().get("top_window_d", 2 / 3)
    lo, hi = -0.5 * window, 0.9 * window
    at = lambda step: band_error(work, chain, estimator="top_centres", surface_step_d=step)
    for _ in range(30):
        if at(0.5 * (lo + hi))[0] < 0:
            lo = 0.5 * (lo + hi)
        else:
            hi = 0.5 * (lo + hi)
    return 0.5 * (lo + hi), at(0.5 * (lo + hi))


def depth_under_surface(work, seen):
    """Centre height minus the DEM's surface of its column (mm), and whether it is in the band."""
    o = budget.options()
    with h5py.File(f"{work}/run.h5", "r") as f:
        fz, fx = np.asarray(f["fields/z"]), np.asarray(f["fields/x"])
        height = np.where(np.asarray(f["fields/bed_height_valid"]).astype(bool),
                          np.asarray(f["fields/bed_height"]), np.nan)
    x, y, z = seen[:, 2], seen[:, 4], budget.PLATE_Z - seen[:, 3]  # plate (X, Y, Z) -> chute
    ix = np.clip(np.searchsorted(fx, x) - 1, 0, len(fx) - 1)
    ix = np.where(np.abs(fx[np.clip(ix + 1, 0, len(fx) - 1)] - x) < np.abs(fx[ix] - x),
                  np.clip(ix + 1, 0, len(fx) - 1), ix)
    surface = np.array([np.interp(zz, fz, height[:, j]) for zz, j in zip(z, ix)])
    in_station = (z >= o["z_range_m"][0]) & (z <= o["z_range_m"][1])
    in_band = in_station & (np.abs(fx[ix] - o["band_centre_m"]) <= o["band_width_m"] / 2 + 1e-12)
    return 1e3 * (y - surface), in_station, in_band


def main():
    args = sys.argv[1:]
    find_step = "--step" in args
    args = [a for a in args if a != "--step"]
    while args and args[0] == "--set":
        key, value = args[1].split("=", 1)
        OVERRIDES[key] = yaml.safe_load(value)
        args = args[2:]
    if find_step:
        print("| recording | surface_step_d | band mean error / RMS after (mm) |")
        print("|---|---|---|")
        for work in args:
            s, after = step(work)
            print(f"| {work} | {s:.4f} | {after[0]:+.2f} / {after[1]:.2f} |")
        return
    print(f"bedheight: {options()}")
    for work in args:
        rows = np.loadtxt(f"{work}/all/render/beads/truth_tracks.csv", delimiter=",", skiprows=1)
        seen_rows = (rows[:, 6:9] >= 0.5).sum(axis=1) >= 2
        print(f"\n### {work}\n")
        depth, station, band = depth_under_surface(work, rows)
        print("| centre under the surface (mm) | beads (band) | seen (band) | seen (station) |")
        print("|---|---|---|---|")
        for lo, hi in zip(DEPTHS[:-1], DEPTHS[1:]):
            at = (depth >= lo) & (depth < hi)
            nb, ns = (at & band).sum(), (at & station).sum()
            share_b = (at & band & seen_rows).sum() / nb if nb else np.nan
            share_s = (at & station & seen_rows).sum() / ns if ns else np.nan
            print(f"| {lo:+.1f} to {hi:+.1f} | {nb} | {share_b:.2f} | {share_s:.2f} |")
        seen = rows[seen_rows]
        every = error(work, seen)
        whole, windows = [], []
        frames = int(rows[:, 1].max()) + 1
        for k in range(SAMPLES):
            sample = seen[seen[:, 0].astype(np.int64) % SAMPLES == k]
            whole.append(error(work, sample))
            for start in range(0, frames - WINDOW + 1, WINDOW):
                part = sample[(sample[:, 1] >= start) & (sample[:, 1] < start + WINDOW)]
                windows.append(error(work, part))
        whole, windows = np.array(whole), np.array(windows)
        print("\nbed height, band mean error / RMS (mm) against the DEM over the station:\n")
        print("| points | mean error | RMS | samples |")
        print("|---|---|---|---|")
        print(f"| every seen bead ({frames} frames) | {every[0]:+.2f} | {every[1]:.2f} | 1 |")
        for name, e in (("5 % samples, whole recording", whole),
                        (f"5 % samples, {WINDOW}-frame windows", windows)):
            ok = np.isfinite(e[:, 0])
            m = e[ok]
            print(f"| {name} | {m[:, 0].mean():+.2f} ± {m[:, 0].std(ddof=1):.2f} "
                  f"(range {m[:, 0].min():+.2f} to {m[:, 0].max():+.2f}) | "
                  f"{m[:, 1].mean():.2f} | {ok.sum()} of {len(e)} |")
        share = np.mean(np.abs(windows[np.isfinite(windows[:, 0]), 0]) <= 0.3)
        print(f"\nShare of {WINDOW}-frame samples with |mean error| <= 0.3 mm: {share:.2f}")


if __name__ == "__main__":
    main()
