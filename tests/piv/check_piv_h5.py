"""Opens a field written by `chutelab piv` with h5py: named dimensions and the contract's names."""
import sys

import h5py
import numpy as np

with h5py.File(sys.argv[1], "r") as f:
    assert f.attrs["kind"] == "piv_field", f.attrs["kind"]
    for name in ("u", "v", "flag", "peak_ratio"):
        dims = [f[name].dims[i][0].name for i in range(3)]
        assert dims == ["/pair", "/y", "/x"], (name, dims)
    for name in ("mean/u", "mean/v", "std/u", "std/v", "count"):
        dims = [f[name].dims[i][0].name for i in range(2)]
        assert dims == ["/y", "/x"], (name, dims)
    u = f["u"][...]
    assert u.shape == (1, f["y"].shape[0], f["x"].shape[0]), u.shape
    assert np.all(np.isfinite(u))
    assert set(np.unique(f["flag"][...])) <= {0, 1, 2}
    for attr in ("dt", "px_per_m", "config", "inputs"):
        assert attr in f.attrs, attr
print("h5py reads the PIV field with named dimensions")
