"""Opens a field written by chutelab core with h5py and checks values and dimension scales."""
import sys

import h5py
import numpy as np

with h5py.File(sys.argv[1], "r") as f:
    u = f["u"][...]
    assert u.shape == (2, 2, 3), u.shape
    assert np.allclose(u.ravel(), 0.5 * np.arange(12)), u
    names = [f["u"].dims[i][0].name for i in range(3)]
    assert names == ["/pair", "/y", "/x"], names
    assert f.attrs["kind"] == "test_field", f.attrs["kind"]
    assert abs(f.attrs["dt"] - 0.001) < 1e-15
print("h5py reads the field with named dimensions")
