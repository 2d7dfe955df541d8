#!/usr/bin/env python3
"""Compare the surface fields of two `chutelab dem` run files (e.g. the paper spring and a softer
one): surface velocity (streamwise z, spanwise x) and bed height on their common (z, x) grid,
where both runs sampled the surface, plus centreline values at a few stations.

    compare_runs.py REFERENCE.h5 OTHER.h5 [--stations 0.2 0.4 0.6] [--min-samples 50]
"""
import argparse
import sys

import h5py
import numpy as np


def load(path):
    with h5py.File(path, "r") as f:
        g = f["fields"]
        out = {k: g[k][...] for k in ("x", "z", "surface_velocity_z", "surface_velocity_x",
                                     "bed_height", "bed_height_valid", "surface_samples")}
        out["average"] = (g.attrs["average_from"], g.attrs["average_to"])
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("reference")
    parser.add_argument("other")
    parser.add_argument("--stations", type=float, nargs="+", default=[0.2, 0.4, 0.6])
    parser.add_argument("--min-samples", type=float, default=50,
                        help="surface samples a column needs in both runs to be compared")
    args = parser.parse_args()
    a, b = load(args.reference), load(args.other)
    if a["x"].shape != b["x"].shape or a["z"].shape != b["z"].shape or not (
            np.allclose(a["x"], b["x"]) and np.allclose(a["z"], b["z"])):
        sys.exit("compare_runs: the two runs have different field grids")
    both = (a["surface_samples"] >= args.min_samples) & (b["surface_samples"] >= args.min_samples)
    bed = both & (a["bed_height_valid"] > 0) & (b["bed_height_valid"] > 0)
    print(f"averaging windows: {a['average'][0]:.3f}-{a['average'][1]:.3f} s and "
          f"{b['average'][0]:.3f}-{b['average'][1]:.3f} s; {both.sum()} (z, x) columns compared "
          f"({bed.sum()} with a bed height in both)")
    for key, unit, scale in (("surface_velocity_z", "m/s", 1), ("surface_velocity_x", "m/s", 1),
                             ("bed_height", "mm", 1e3)):
        mask = bed if key == "bed_height" else both
        ref, oth = a[key][mask] * scale, b[key][mask] * scale
        diff = oth - ref
        print(f"{key:20s} reference mean {ref.mean():8.4f} {unit}, other mean {oth.mean():8.4f} "
              f"{unit}; difference: mean {diff.mean():+8.4f}, RMS {np.sqrt((diff**2).mean()):.4f}, "
              f"max |{np.abs(diff).max():.4f}| {unit}; RMS / reference RMS "
              f"{np.sqrt((diff**2).mean()) / np.sqrt((ref**2).mean()):.3f}")
    centre = int(np.argmin(np.abs(a["x"])))
    print("centreline (x = %.4f m): station z (m), v_z (m/s), v_x (m/s), bed height (mm): "
          "reference | other" % a["x"][centre])
    for z in args.stations:
        k = int(np.argmin(np.abs(a["z"] - z)))
        row = [a["z"][k]]
        for run in (a, b):
            row += [run["surface_velocity_z"][k, centre], run["surface_velocity_x"][k, centre],
                    1e3 * run["bed_height"][k, centre]]
        print("  %.3f  %.3f %+.3f %.1f | %.3f %+.3f %.1f" % tuple(row))


if __name__ == "__main__":
    main()
