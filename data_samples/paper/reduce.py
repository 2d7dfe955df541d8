#!/usr/bin/env python3
"""The reduced product of a chutelab DEM run, for data_samples/paper/.

    reduce.py RUN.h5 OUT.h5 [--snapshot]

Keeps what the validation reads: the root attributes (kind, config, provenance, dt, ...), the
averaged surface fields and bed height with their standard deviations and sample counts
(fields/, on the run's z and x, with dimension scales) and the outflow series if it has one; with
--snapshot also the last snapshot (the report's top view). The 3-D fields, the snapshots at
the camera rate and the tracers, which only the renderer and ParaView need, are left out: a
paper-scale run is 150 MB, its reduced product 0.7 MB (4 MB with the snapshot).
"""
import os
import sys

import h5py


def copy_dataset(src, dst, name):
    data = src[name]
    out = dst.create_dataset(name, data=data[()], compression="gzip" if data.size >= 4096 else None,
                             shuffle=data.size >= 4096)
    for key, value in data.attrs.items():
        if key not in ("DIMENSION_LIST", "REFERENCE_LIST", "CLASS", "NAME"):
            out.attrs[key] = value
    return out


def main(argv):
    if len(argv) not in (3, 4) or (len(argv) == 4 and argv[3] != "--snapshot"):
        sys.exit(__doc__)
    source, target = argv[1], argv[2]
    with h5py.File(source, "r") as src:
        kind = src.attrs.get("kind")
        if kind not in ("dem_run", b"dem_run"):
            sys.exit(f"reduce.py: {source} is not a dem_run product (kind {kind!r})")
        with h5py.File(target + ".tmp", "w") as dst:
            for key, value in src.attrs.items():
                dst.attrs[key] = value
            fields = dst.create_group("fields")
            for key, value in src["fields"].attrs.items():
                fields.attrs[key] = value
            scales = {}
            for axis in ("z", "y", "x"):
                scales[axis] = copy_dataset(src, dst, f"fields/{axis}")
                scales[axis].make_scale(axis)
            for name, data in src["fields"].items():
                if data.ndim != 2:
                    continue  # the axes are done; the 3-D fields are left out
                out = copy_dataset(src, dst, f"fields/{name}")
                out.dims[0].attach_scale(scales["z"])
                out.dims[1].attach_scale(scales["x"])
            for name in src.get("outflow", {}):  # an imported run (dem import) has none
                copy_dataset(src, dst, f"outflow/{name}")
            if len(argv) == 4:
                last = sorted(src["snapshots"])[-1]
                group = dst.create_group(f"snapshots/{last}")
                for key, value in src["snapshots"][last].attrs.items():
                    group.attrs[key] = value
                for name in src["snapshots"][last]:
                    copy_dataset(src, dst, f"snapshots/{last}/{name}")
    os.replace(target + ".tmp", target)


if __name__ == "__main__":
    main(sys.argv)
