#!/usr/bin/env python3
"""The spanwise surface speed along the chute, from reduced DEM runs (paper finding 1).

    spanwise_along.py RUN.h5 [RUN.h5 ...] [--start -0.08] [--step 0.04] [--band 0.025]
                      [--inner 0.025] [--min-share 0.1]

At stations z = start, start + step, ... (as far as the fields go) it averages the
time-averaged spanwise surface velocity v_x over the cells within band/2 of z (weighted by
their samples; cells that saw the surface in less than min_share of the samples are left out),
then prints, in mm/s, max |v_x| across the inner width (|x| < inner) and across the whole width
(walls included). Averaging a band before taking the maximum keeps the cell noise (~0.02 m/s
std over 500 samples per cell) from lifting the maximum, which a single row of cells does.
"""
import argparse

import h5py
import numpy as np


def along(path, start, step, band, inner, min_share):
    """The stations and, at each, max |v_x| over the inner and the whole width."""
    with h5py.File(path, "r") as f:
        fields = f["fields"]
        z, x = fields["z"][()], fields["x"][()]
        vx = fields["surface_velocity_x"][()]
        # Cells at the dry edge of the bed see the surface in a few samples only: left out.
        n = fields["surface_samples"][()]
        n = np.where(n >= min_share * fields.attrs["samples"], n, 0)
    stations = np.arange(start, z[-1] - band / 2 + 1e-9, step)
    rows_inner, rows_full = [], []
    for zc in stations:
        rows = np.abs(z - zc) <= band / 2
        counts = n[rows].sum(axis=0)
        profile = (vx[rows] * n[rows]).sum(axis=0) / np.maximum(counts, 1)
        rows_inner.append(np.abs(profile[np.abs(x) < inner]).max())
        rows_full.append(np.abs(profile).max())
    return stations, rows_inner, rows_full


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+")
    parser.add_argument("--start", type=float, default=-0.08, help="first station, m")
    parser.add_argument("--step", type=float, default=0.04, help="station spacing, m")
    parser.add_argument("--band", type=float, default=0.025, help="z band per station, m")
    parser.add_argument("--inner", type=float, default=0.025, help="inner half width, m")
    parser.add_argument("--min-share", type=float, default=0.1,
                        help="least share of the samples in which a cell saw the surface")
    args = parser.parse_args()
    width = max(len(p) for p in args.runs) + 8
    header = None
    for path in args.runs:
        stations, inner, full = along(path, args.start, args.step, args.band, args.inner,
                                      args.min_share)
        line = " ".join(f"{s * 100:4.0f}" for s in stations)
        if line != header:
            print(f"{'z, cm':<{width}}{line}")
            header = line
        print(f"{path + ' inner':<{width}}" + " ".join(f"{1000 * v:4.0f}" for v in inner))
        print(f"{path + ' full':<{width}}" + " ".join(f"{1000 * v:4.0f}" for v in full))


if __name__ == "__main__":
    main()
