#!/usr/bin/python3
"""Where the bed height from bead recordings goes wrong (issue 29): the same `bedheight`
(data_samples/paper/bedheight_beads.yaml) run on four sets of points from one recording, each
scored against the run's own fields/bed_height (the half maximum of the solid fraction) over
the station, the same band columns on both sides:

  A  every bead of the DEM's view frames      (the estimator itself: the DEM's definition)
  B  every tracer (5 %)                        (+ sampling the bed by tracers)
  C  the tracers at least half seen by two     (+ what the cameras can see: the top layers)
     or more cameras (the render's truth)
  D  the chain's tracks (chutelab ptv)         (+ detection, matching, sphere fits, tracking)


    PYTHONPATH=build/python bench/ptv/bed_error_budget.py SCRATCH [RATES]

A is the DEM's definition only for `estimator: solid_fraction`; the bead config now states
`top_centres`, whose step belongs to what the cameras see (bed_sampling.py measures it), so
this budget runs solid_fraction, the estimator it was written to split.

SCRATCH as data_samples/paper/make_beads's (SCRATCH/rpmN/beads/ with run.h5 holding view
frames, render/beads/truth_tracks.csv and tracks.h5); RATES default 0 4 8 16. Prints Markdown.
"""
import sys
from pathlib import Path

import h5py
import numpy as np
import yaml

import chutelab

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench" / "ptv"))
import beads_paper_score  # noqa: E402  (the band rule and the score)

TRACER_EVERY = 20  # make_beads's render: every 20th id is a tracer (5 %)
PLATE_Z = 0.4      # the PTV world (plate) frame: X = x, Y = -(z - 0.4), Z = y


def options():
    o = yaml.safe_load((ROOT / "data_samples" / "paper" / "bedheight_beads.yaml").read_text())
    return o["bedheight"]


def budget_options():
    o = {**options(), "estimator": "solid_fraction"}
    for key in ("top_window_d", "surface_step_d"):
        o.pop(key, None)
    return o


def view_points(run):
    """Every particle of the view frames in the plate frame, sorted by id then frame."""
    ids, frames, world = [], [], []
    with h5py.File(run, "r") as f:
        for n, key in enumerate(sorted(f["views"].keys())):
            p = np.asarray(f["views"][key]["position"])
            ids.append(np.asarray(f["views"][key]["id"]))
            frames.append(np.full(len(p), n))
            world.append(np.stack([p[:, 0], -(p[:, 2] - PLATE_Z), p[:, 1]], axis=1))
    ids, frames, world = np.concatenate(ids), np.concatenate(frames), np.concatenate(world)
    order = np.lexsort((frames, ids))
    return ids[order], frames[order], world[order]


def tracks(ids, frames, world):
    return chutelab.Tracks(ids.astype(np.int64), frames.astype(np.int64), world[:, 0],
                           world[:, 1], world[:, 2], dt_s=5e-4)


def band_errors(work, bed):
    """beads_paper_score.score_bed on a BedHeight held in memory: the band's mean error and RMS
    (mm) against the DEM and the z cells scored (NaN, NaN, 0 when none is)."""
    with h5py.File(f"{work}/run.h5", "r") as f:
        fz, fx = np.asarray(f["fields/z"]), np.asarray(f["fields/x"])
        dem_height = np.asarray(f["fields/bed_height"])
        ok = np.asarray(f["fields/bed_height_valid"]).astype(bool)
    o = options()
    height = np.asarray(bed.height)
    valid = np.asarray(bed.valid).astype(bool) & np.isfinite(height)
    profile = beads_paper_score.band_profile(np.asarray(bed.x), height, valid, o["band_centre_m"],
                                             o["band_width_m"])
    dem = beads_paper_score.band_profile(fx, dem_height, ok, o["band_centre_m"], o["band_width_m"])
    at = np.interp(np.asarray(bed.z), fz, dem)
    use = np.isfinite(profile) & np.isfinite(at)
    if not use.any():
        return np.nan, np.nan, 0
    error = 1e3 * (profile[use] - at[use])
    return error.mean(), np.sqrt(np.mean(error**2)), int(use.sum())


def score(work, bed):
    mean, rms, cells = band_errors(work, bed)
    return f"{mean:+.2f} / {rms:.2f} ({cells})"


def main():
    scratch = sys.argv[1]
    rates = [int(r) for r in sys.argv[2:]] or [0, 4, 8, 16]
    print("| rpm | A every bead | B every tracer | C tracers half seen by >= 2 cameras | "
          "D the chain's tracks | tracks (D) |")
    print("|---|---|---|---|---|---|")
    for rpm in rates:
        work = f"{scratch}/rpm{rpm}/beads"
        ids, frames, world = view_points(f"{work}/run.h5")
        truth = np.loadtxt(f"{work}/render/beads/truth_tracks.csv", delimiter=",", skiprows=1)
        seen = (truth[:, 6:9] >= 0.5).sum(axis=1) >= 2
        t = truth[seen]
        order = np.lexsort((t[:, 1], t[:, 0]))
        t = t[order]
        tracer = ids % TRACER_EVERY == 0
        chain = chutelab.Tracks.load(f"{work}/tracks.h5")
        sets = [tracks(ids, frames, world), tracks(ids[tracer], frames[tracer], world[tracer]),
                tracks(t[:, 0], t[:, 1], t[:, 2:5]), chain]
        cells = [score(work, chutelab.bed_height(s, **budget_options())) for s in sets]
        print(f"| {rpm} | " + " | ".join(cells) + f" | {chain.track_count} |")
    print("\nEach cell: mean error / RMS (mm) against the DEM over the station (z cells scored).")


if __name__ == "__main__":
    main()
