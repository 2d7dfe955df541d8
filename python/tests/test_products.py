"""chutelab.open and chutelab.read on every product the samples and the demo make.

The products are made once per session by the command ($CHUTELAB_EXE) on data_samples with short
settings; values are cross-checked against h5py (a test may read the format by hand).
"""
import os
import pathlib
import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest
import yaml

import chutelab

SAMPLES = pathlib.Path(os.environ.get("CHUTELAB_SOURCE_DIR", ".")) / "data_samples"


def geometry(key):
    return yaml.safe_load((SAMPLES / "piv" / "geometry.yaml").read_text())[key]


@pytest.fixture(scope="session")
def products(tmp_path_factory, exe, samples):
    assert samples == SAMPLES

    def run(*args):
        done = subprocess.run([exe, "-q", *map(str, args)], capture_output=True, text=True)
        assert done.returncode == 0, done.stderr

    out = tmp_path_factory.mktemp("products")
    heights = [line.split() for line in (SAMPLES / "plates" / "heights.txt").read_text().splitlines()
               if line.strip()]
    for cam in ("cam1", "cam2", "cam3"):
        images = [a for z, f in heights for a in ("--image", f"{z}={SAMPLES}/plates/{cam}/{f}")]
        run("calibrate", "--plate", SAMPLES / "plates" / "plate.yaml", *images,
            "--out", out / f"{cam}.yaml")
    frames = [a for cam in ("cam1", "cam2", "cam3")
              for a in ("--frames", f"{SAMPLES}/ptv/{cam}/000[0-3]?.png")]
    cameras = [a for cam in ("cam1", "cam2", "cam3") for a in ("--camera", out / f"{cam}.yaml")]
    run("ptv", *cameras, *frames, "--out", out / "tracks.h5")
    run("bedheight", "--config", SAMPLES / "configs" / "bedheight.yaml",
        "--tracks", out / "tracks.h5", "--out", out / "bed.h5")
    run("piv", "--sequence", SAMPLES / "piv" / "frame_%05d.png", "--pairing", "ab", "--last", 3,
        "--out", out / "piv.h5", "--set", f"piv.px_per_m={geometry('px_per_m')}",
        "--set", f"piv.dt_s={geometry('dt_s')}")
    run("dem", "--config", SAMPLES / "scenes" / "small.yaml", "--out", out / "dem.h5",
        "--set", "dem.run.end_time=0.03", "--set", "dem.run.average_time=0.01",
        "--set", "dem.run.snapshot_interval=0.01", "--set", "dem.run.checkpoint_interval=0.01",
        "--set", "dem.feed.tracer_fraction=0.5")
    return out


def h5_datasets(path):
    """{path: (is_scale, array)} of every dataset, read with h5py."""
    found = {}

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset):
            found[name] = (h5py.h5ds.is_scale(obj.id), obj[()])

    with h5py.File(path, "r") as f:
        f.visititems(visit)
    return found


def check_against_h5py(ds, path):
    """Every dataset of the file is in ds with its dtype and values, every root attribute too."""
    for name, (is_scale, array) in h5_datasets(path).items():
        var = ds[name.rsplit("/", 1)[-1] if is_scale else name]
        assert var.dtype == array.dtype, name
        assert var.shape == array.shape, name
        np.testing.assert_array_equal(var.values, array, err_msg=name)
    with h5py.File(path, "r") as f:
        for key, value in f.attrs.items():
            value = value.decode() if isinstance(value, bytes) else value
            assert ds.attrs[key] == value, key


def check_provenance(ds, kind):
    assert ds.attrs["kind"] == kind
    assert ds.attrs["program"] == "chutelab"
    assert ds.attrs["program_version"] == chutelab.__version__
    for key in ("created", "config", "inputs"):
        assert isinstance(ds.attrs[key], str), key
    assert yaml.safe_load(ds.attrs["config"])  # the effective configuration, as YAML


def units(ds, name):
    return ds[name].attrs.get("units")


def test_piv_field(products):
    path = products / "piv.h5"
    ds = chutelab.open(path)
    check_provenance(ds, "piv_field")
    check_against_h5py(ds, path)
    assert ds.sizes["pair"] == 2
    for name in ("u", "v", "flag", "peak_ratio", "velocity/u", "velocity/v"):
        assert ds[name].dims == ("pair", "y", "x"), name
    for name in ("mean/u", "mean/v", "std/u", "std/v", "count", "mean/velocity_u"):
        assert ds[name].dims == ("y", "x"), name
    assert {"x", "y", "pair"} <= set(ds.indexes)
    assert units(ds, "x") == units(ds, "y") == "px"
    assert units(ds, "u") == units(ds, "mean/u") == units(ds, "std/v") == "px/pair"
    assert units(ds, "velocity/u") == units(ds, "mean/velocity_v") == "m/s"
    assert units(ds, "flag") is None and units(ds, "count") is None
    assert ds.attrs["px_per_m"] == pytest.approx(geometry("px_per_m"))
    assert ds["pair"].attrs["images"].count("\n") == 2
    # A label-based selection works as xarray users expect.
    assert float(ds["u"].sel(pair=1).isel(x=3, y=2)) == float(ds["u"].values[1, 2, 3])


def test_ptv_tracks(products):
    path = products / "tracks.h5"
    ds = chutelab.open(path)
    check_provenance(ds, "ptv_tracks")
    check_against_h5py(ds, path)
    assert ds.sizes["track_point"] > 0 and ds.sizes["particle"] >= ds.sizes["track_point"]
    for name in ("X", "U", "AX", "residual_px"):
        assert ds[f"tracks/{name}"].dims == ("track_point",)
    assert ds["particles/cameras"].dims == ("particle",)
    assert {"tracks/id", "tracks/frame", "particles/frame"} <= set(ds.coords)
    assert units(ds, "tracks/X") == units(ds, "particles/Z") == "m"
    assert units(ds, "tracks/W") == "m/s" and units(ds, "tracks/AY") == "m/s^2"
    assert units(ds, "tracks/residual_px") == "px"
    assert ds.attrs["tracks/dt_s"] > 0
    assert ds.attrs["tracks/track_count"] == len(np.unique(ds["tracks/id"]))
    assert str(products / "cam1.yaml") in ds.attrs["inputs"]


def test_bed_height(products):
    path = products / "bed.h5"
    ds = chutelab.open(path)
    check_provenance(ds, "bed_height")
    check_against_h5py(ds, path)
    assert ds["density"].dims == ("z", "x", "y")
    for name in ("raw_height", "height", "valid"):
        assert ds[name].dims == ("z", "x"), name
    assert ds["profile"].dims == ds["profile_valid"].dims == ("z",)
    assert {"z", "x", "y"} <= set(ds.indexes) and ds.sizes["z"] == 12
    assert all(units(ds, n) == "m" for n in ("z", "x", "y", "height", "raw_height", "profile"))
    assert ds.attrs["estimator"] == "solid_fraction" and "band_width_m" in ds.attrs


def test_dem_run(products):
    path = products / "dem.h5"
    ds = chutelab.open(path)
    check_provenance(ds, "dem_run")
    check_against_h5py(ds, path)
    for name in ("solid_fraction", "velocity_x", "velocity_y", "velocity_z"):
        assert ds[f"fields/{name}"].dims == ("z", "y", "x"), name
    for name in ("surface_velocity_z", "surface_velocity_x_std", "bed_height", "bed_height_valid",
                 "bed_height_samples", "surface_samples"):
        assert ds[f"fields/{name}"].dims == ("z", "x"), name
    assert {"z", "y", "x", "component"} <= set(ds.indexes)
    snapshots = sorted({n.split("/")[1] for n in ds.data_vars if n.startswith("snapshots/")})
    assert len(snapshots) >= 2
    for s in snapshots:
        assert ds[f"snapshots/{s}/position"].dims == (f"particle_{s}", "component")
        assert ds[f"snapshots/{s}/radius"].dims == (f"particle_{s}",)
        assert f"snapshots/{s}/time" in ds.attrs
    last = snapshots[-1]
    assert units(ds, f"snapshots/{last}/position") == units(ds, "x") == "m"
    assert units(ds, f"snapshots/{last}/velocity") == units(ds, "fields/velocity_z") == "m/s"
    assert units(ds, f"snapshots/{last}/omega") == "rad/s"
    assert units(ds, "fields/solid_fraction") == "1" and units(ds, "fields/bed_height") == "m"
    assert ds["outflow/mass_rate"].dims == ("outflow_sample",)
    assert units(ds, "outflow/time") == "s" and units(ds, "outflow/mass_rate") == "kg/s"
    assert "outflow/time" in ds.coords
    assert ds["tracers/X"].dims == ("tracer_point",) and units(ds, "tracers/time") == "s"
    assert ds.attrs["fields/samples"] > 0 and ds.attrs["simulated_time"] == pytest.approx(0.03, abs=1e-4)
    z = ds[f"snapshots/{last}/position"].sel(component="z")
    np.testing.assert_array_equal(z.values, ds[f"snapshots/{last}/position"].values[:, 2])


def test_dem_checkpoint(products):
    path = products / "dem.h5.checkpoint.h5"
    ds = chutelab.open(path)
    check_provenance(ds, "dem_checkpoint")
    check_against_h5py(ds, path)
    for name in ("position", "velocity", "omega", "force", "torque"):
        assert ds[f"state/{name}"].dims == ("particle", "component"), name
    assert ds["state/wall_shear"].dims == ("particle", "wall", "component")
    assert ds["state/wall_touch"].dims == ("particle", "wall")
    assert ds["state/pair_ids"].dims == ("contact", "member")
    assert ds["state/pair_spring"].dims == ("contact", "component")
    assert ds["state/sink_mass"].dims == ("sink",)
    assert units(ds, "state/force") == "N" and units(ds, "state/density") == "kg/m^3"
    assert ds.attrs["state/time"] > 0 and "state/step" in ds.attrs


def test_camera_file(products):
    path = products / "cam1.yaml"
    camera = chutelab.read(path)
    assert camera == yaml.safe_load(path.read_text())
    assert camera["name"] == "cam1" and camera["fit"]["rms_px"] < 1
    opened = chutelab.open(str(path))
    if hasattr(chutelab, "Camera"):  # the calibration bindings are built in
        assert isinstance(opened, chutelab.Camera)
        assert yaml.safe_load(opened.to_yaml())["name"] == "cam1"
    else:
        assert opened == camera


def test_read_without_xarray(products, monkeypatch):
    with_xarray = {p: chutelab.open(products / p) for p in ("piv.h5", "tracks.h5", "dem.h5")}
    monkeypatch.setitem(sys.modules, "xarray", None)  # import xarray now fails
    with pytest.raises(ImportError):
        chutelab.open(products / "bed.h5")
    for name, ds in with_xarray.items():
        product = chutelab.read(products / name)
        assert product["attrs"] == ds.attrs
        assert product["dims"] == dict(ds.sizes)
        assert set(product["coords"]) == set(ds.coords)
        assert set(product["data_vars"]) == set(ds.data_vars)
        for part in ("coords", "data_vars"):
            for var, entry in product[part].items():
                assert isinstance(entry["data"], np.ndarray), var
                assert entry["dims"] == ds[var].dims, var
                assert entry["attrs"] == ds[var].attrs, var
                np.testing.assert_array_equal(entry["data"], ds[var].values, err_msg=var)


def test_read_one_group(products):
    fields = chutelab.read(products / "dem.h5", group="fields")
    assert set(fields["coords"]) == {"x", "y", "z"}
    assert all(name.startswith("fields/") for name in fields["data_vars"])
    assert fields["attrs"]["kind"] == "dem_run"  # the provenance always comes along
    with pytest.raises(ValueError, match="no group or dataset 'nowhere'"):
        chutelab.read(products / "dem.h5", group="nowhere")


def test_file_without_kind(tmp_path):
    # As the demo's truth_tracks.h5: the tracks layout written by hand with h5py, no provenance.
    path = tmp_path / "truth_tracks.h5"
    with h5py.File(path, "w") as f:
        f["tracks/id"] = np.array([1, 1, 2], dtype=np.int64)
        f["tracks/frame"] = np.array([0, 1, 0], dtype=np.int64)
        f["tracks/X"] = np.array([0.1, 0.2, 0.3])
    ds = chutelab.open(path, kind="ptv_tracks")
    assert ds["tracks/X"].dims == ("track_point",) and units(ds, "tracks/X") == "m"
    assert "kind" not in ds.attrs and "tracks/id" in ds.coords


def one_line(error):
    message = str(error.value)
    assert "\n" not in message
    return message


def test_bad_files(products, tmp_path):
    text = tmp_path / "notes.h5"
    text.write_text("not a product\n")
    with pytest.raises(ValueError) as error:
        chutelab.open(text)
    assert one_line(error) == f"{text}: not an HDF5 file"

    truncated = tmp_path / "truncated.h5"
    data = (products / "dem.h5").read_bytes()
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises((ValueError, OSError)) as error:
        chutelab.open(truncated)
    assert str(truncated) in one_line(error)

    with pytest.raises(ValueError) as error:
        chutelab.open(products / "bed.h5", kind="piv_field")
    assert one_line(error) == f"{products / 'bed.h5'}: a bed_height product, expected piv_field"

    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["data"] = np.arange(3)
    with pytest.raises(ValueError) as error:
        chutelab.read(foreign)
    assert one_line(error) == (f"{foreign}: not a chutelab product (no root attribute 'kind'; "
                               "kind= reads it as one)")

    with pytest.raises(ValueError) as error:
        chutelab.open(tmp_path / "missing.h5")
    assert str(tmp_path / "missing.h5") in one_line(error)

    plate = tmp_path / "plate.yaml"
    shutil.copy(SAMPLES / "plates" / "plate.yaml", plate)
    with pytest.raises(ValueError) as error:
        chutelab.open(plate)
    assert str(plate) in one_line(error)

    # A product with an external link (issue 31 row 14): refused by name, not read without it.
    linked = tmp_path / "linked.h5"
    shutil.copy(products / "piv.h5", linked)
    with h5py.File(linked, "a") as f:
        f["borrowed"] = h5py.ExternalLink(str(foreign), "/data")
    with pytest.raises(ValueError) as error:
        chutelab.open(linked)
    assert one_line(error) == (f"{linked}: /borrowed is an external link to another file; "
                               "only the file given is read")
