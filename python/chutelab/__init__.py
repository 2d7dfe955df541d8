"""chutelab: PIV, camera calibration, 3D-PTV and DEM for granular chute flows.

The engines take and return NumPy arrays; every product file opens as an xarray Dataset
(chutelab.open) or as plain dicts of arrays (chutelab.read). See docs/python.md.
"""
from ._chutelab import *  # noqa: F401,F403
from ._chutelab import __version__, _image_address  # noqa: F401
from .products import open, read  # noqa: F401,A004
