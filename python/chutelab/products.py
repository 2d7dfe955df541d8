"""Products in Python: chutelab.open (xarray.Dataset) and chutelab.read (plain dicts).

Every HDF5 product is read whole by one generic reader in C++ (_chutelab._read_h5, over core's
H5File): each dataset in its own dtype, with its attributes and the HDF5 dimension scales the
writers attach. Nothing here parses a layout: the tables below only name the dimensions that
carry no dimension scale and give the units of docs/formats.md, per product kind.

Naming: a variable is named by its path in the file ("u", "mean/u", "tracks/X",
"snapshots/000010/position"), except a dimension scale, which becomes the coordinate named by
its dimension ("x", not "fields/x"). Root attributes (the provenance: kind, program,
program_version, created, config, inputs, and the kind's own) are the Dataset's attributes;
a group's attributes follow as "group/name" ("tracks/dt_s", "fields/samples",
"snapshots/000010/time").
"""
import builtins
import os
import re

import numpy as np

from . import _chutelab

# Dimensions of the datasets without dimension scales: (path pattern, dimension names); "{0}"
# is the pattern's first group. The first full match wins.
_DIMS = {
    "ptv_tracks": [
        (r"tracks/.*", ("track_point",)),
        (r"particles/.*", ("particle",)),
    ],
    "dem_run": [
        (r"snapshots/(\d+)/(position|velocity|omega)", ("particle_{0}", "component")),
        (r"snapshots/(\d+)/.*", ("particle_{0}",)),
        (r"fields/.*", ("z", "x")),  # bed_height_valid carries no scales
        (r"outflow/.*", ("outflow_sample",)),
        (r"tracers/.*", ("tracer_point",)),
    ],
    "dem_checkpoint": [
        (r"state/(position|velocity|omega|force|torque)", ("particle", "component")),
        (r"state/wall_shear", ("particle", "wall", "component")),
        (r"state/wall_touch", ("particle", "wall")),
        (r"state/pair_ids", ("contact", "member")),
        (r"state/pair_spring", ("contact", "component")),
        (r"state/sink_.*", ("sink",)),
        (r"state/.*", ("particle",)),
    ],
}

# Units of the datasets that carry no `units` attribute: (path pattern, units). "1" is
# dimensionless; counts, flags and ids have none.
_UNITS = {
    "piv_field": [
        (r"x|y", "px"),
        (r"u|v|mean/[uv]|std/[uv]", "px/pair"),
        (r"velocity/[uv]|mean/velocity_[uv]", "m/s"),
        (r"peak_ratio", "1"),
    ],
    "ptv_tracks": [
        (r"(tracks|particles)/[XYZ]", "m"),
        (r"tracks/[UVW]", "m/s"),
        (r"tracks/A[XYZ]", "m/s^2"),
        (r".*/residual_px", "px"),
    ],
    "bed_height": [
        (r"z|x|y|raw_height|height|profile", "m"),
    ],
    "dem_run": [
        (r"snapshots/\d+/(position|radius)", "m"),
        (r"snapshots/\d+/velocity", "m/s"),
        (r"snapshots/\d+/omega", "rad/s"),
        (r"fields/([xyz]|bed_height|bed_height_std)", "m"),
        (r"fields/solid_fraction", "1"),
        (r"fields/(velocity_[xyz]|surface_velocity_[zx](_std)?)", "m/s"),
        (r"outflow/time", "s"),
        (r"outflow/mass_rate", "kg/s"),
        (r"outflow/holdup_mass", "kg"),
        (r"tracers/time", "s"),
        (r"tracers/[XYZ]", "m"),
    ],
    "dem_checkpoint": [
        (r"state/(position|radius|wall_shear|pair_spring)", "m"),
        (r"state/velocity", "m/s"),
        (r"state/omega", "rad/s"),
        (r"state/force", "N"),
        (r"state/torque", "N m"),
        (r"state/density", "kg/m^3"),
        (r"state/sink_mass", "kg"),
    ],
}

# Datasets that label others along their dimension without being a dimension scale: they become
# (non-index) coordinates.
_COORDS = {
    "ptv_tracks": r"tracks/(id|frame)|particles/frame",
    "dem_run": r"outflow/time|tracers/(id|frame|time)",
}

# The component axis of [n, 3] vectors: chute frame (x spanwise, y up, z streamwise).
_COMPONENTS = np.array(["x", "y", "z"])

_CAMERA_SUFFIXES = (".yaml", ".yml")


def _first(rules, path):
    for pattern, value in rules:
        match = re.fullmatch(pattern, path)
        if match:
            return value, match.groups()
    return None, ()


def _read_camera(path):
    """A camera file as the dict of its YAML, after the calibration module's reader accepted it."""
    _chutelab._check_camera(path)  # ValueError naming the file and key
    import yaml  # python3-yaml; only camera files need it

    with builtins.open(path, encoding="utf-8") as f:
        return yaml.safe_load(f)


def read(path, group=None, kind=None):
    """A product as plain dicts of NumPy arrays, without xarray.

    The layout is xarray's Dataset.to_dict(data=True) with arrays for lists, so
    xarray.Dataset.from_dict(read(path)) is open(path):
      {"attrs": {...}, "dims": {name: size},
       "coords": {name: {"dims": (...), "data": ndarray, "attrs": {"units": ...}}},
       "data_vars": {name: {...}}}
    `group` reads only the datasets under one group ("fields", "snapshots/000010"); `kind`, if
    given, is the product kind expected (and the kind of a file without a `kind` attribute,
    such as one written by hand in a product's layout). A camera file (.yaml) gives the dict of its YAML.
    Bad files raise ValueError (or OSError) with one line naming the file.
    """
    path = os.fspath(path)
    if path.endswith(_CAMERA_SUFFIXES):
        camera = _read_camera(path)
        if kind is not None and kind != "camera_model":
            raise ValueError(f"{path}: a camera file, expected a {kind} product")
        return camera
    raw = _chutelab._read_h5(path, group or "")
    root = raw["groups"].get("", {})
    product = root.get("kind")
    if not isinstance(product, str) or not product:
        # Files made by hand in a product's layout (the demo's truth_tracks.h5) carry no kind:
        # as the owners' readers do, take the caller's word for it.
        if kind is None:
            raise ValueError(f"{path}: not a chutelab product (no root attribute 'kind'; "
                             "kind= reads it as one)")
        product = kind
    elif kind is not None and product != kind:
        raise ValueError(f"{path}: a {product} product, expected {kind}")

    attrs = dict(root)
    for name, group_attrs in raw["groups"].items():
        if name:
            attrs.update({f"{name}/{key}": value for key, value in group_attrs.items()})

    dim_rules = _DIMS.get(product, [])
    unit_rules = _UNITS.get(product, [])
    coord_pattern = _COORDS.get(product)
    coords, data_vars, sizes = {}, {}, {}
    for ds_path, entry in raw["datasets"].items():
        data = entry["data"]
        leaf = ds_path.rsplit("/", 1)[-1]
        if entry["is_scale"] and data.ndim == 1:
            name, dims = leaf, (leaf,)
        else:
            name = ds_path
            template, groups = _first(dim_rules, ds_path)
            dims = tuple(
                scale.rsplit("/", 1)[-1] if scale
                else template[k].format(*groups) if template and k < len(template)
                else f"{ds_path.replace('/', '_')}_dim_{k}"
                for k, scale in enumerate(entry["scales"]))
        var_attrs = dict(entry["attrs"])
        if "units" not in var_attrs:
            units, _ = _first(unit_rules, ds_path)
            if units is not None:
                var_attrs["units"] = units
        for dim, size in zip(dims, data.shape):
            if sizes.setdefault(dim, size) != size:
                raise ValueError(f"{path}: dataset '{ds_path}' has {size} along '{dim}', "
                                 f"other datasets {sizes[dim]}")
        is_coord = dims == (name,) or (coord_pattern and re.fullmatch(coord_pattern, ds_path))
        (coords if is_coord else data_vars)[name] = {"dims": dims, "data": data,
                                                     "attrs": var_attrs}
    if "component" in sizes and sizes["component"] == len(_COMPONENTS):
        coords["component"] = {"dims": ("component",), "data": _COMPONENTS.copy(), "attrs": {}}
    return {"attrs": attrs, "dims": sizes, "coords": coords, "data_vars": data_vars}


def open(path, group=None, kind=None):  # noqa: A001 (chutelab.open, as xarray.open_dataset)
    """A product as an xarray.Dataset: named dimensions, coordinates, units in attrs["units"],
    the provenance and the product's attributes as the Dataset's attributes (see read).
    A camera file (.yaml) gives a chutelab.Camera where the calibration bindings are built in,
    else the dict of its YAML (as read). The data are in memory; the file is closed.
    """
    path = os.fspath(path)
    if path.endswith(_CAMERA_SUFFIXES):
        camera = getattr(_chutelab, "Camera", None)
        if camera is not None and kind in (None, "camera_model"):
            return camera.load(path)
        return read(path, kind=kind)
    product = read(path, group=group, kind=kind)
    import xarray  # only open() needs it

    return xarray.Dataset.from_dict(product)
