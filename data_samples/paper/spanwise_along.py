#!/usr/bin/env python3
"""The spanwise surface speed along the chute, from reduced DEM runs (paper finding 1).

    spanwise_along.py RUN.h5 [RUN.h5 ...] [--band 0.05] [--inner 0.025]

For each run and each station z = 0, 0.1, ... (as far as the fields go) it averages the
time-averaged spanwise surface velocity v_x over the cells within band/2 of z, then prints
max |v_x| across the inner width (|x| < inner) and across the whole width with the x where it
is. Averaging a band before taking the maximum keeps the cell noise (~0.02 m/s std over 500
samples per cell) from lifting the maximum, which a single cell row does.
"""
import argparse

import h5py
import numpy as np


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+")
    parser.add_argument("--band", type=float, default=0.05, help="z band per station, m")
    parser.add_argument("--inner", type=float, default=0.025, help="inner half width, m")
    args = parser.parse_args()
    for path in args.runs:
        with h5py.File(path, "r") as f:
            fields = f["fields"]
            z, x = fields["z"][()], fields["x"][()]
            vx = fields["surface_velocity_x"][()]
            seen = fields["surface_samples"][()] > 0
        stations = np.arange(0, z[-1] - args.band / 2 + 1e-9, 0.1)
        inner, full, where = [], [], []
        for zc in stations:
            rows = np.abs(z - zc) <= args.band / 2
            counts = seen[rows].sum(axis=0)
            profile = np.where(counts > 0, (vx[rows] * seen[rows]).sum(axis=0) / np.maximum(counts, 1), 0)
            inside = np.abs(x) < args.inner
            inner.append(np.abs(profile[inside]).max())
            k = np.abs(profile).argmax()
            full.append(abs(profile[k]))
            where.append(x[k])
        print(path)
        print("  z, m          " + " ".join(f"{s:6.2f}" for s in stations))
        print("  inner, m/s    " + " ".join(f"{v:6.3f}" for v in inner))
        print("  full, m/s     " + " ".join(f"{v:6.3f}" for v in full))
        print("  at x, cm      " + " ".join(f"{100 * v:6.1f}" for v in where))


if __name__ == "__main__":
    main()
