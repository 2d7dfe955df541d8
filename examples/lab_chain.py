#!/usr/bin/env python3
"""The lab's chain in Python on the bundled samples: calibrate the three PTV cameras from dot
plates, run 3D-PTV on their tracer frames, the bed height from the tracks, PIV on the surface
pairs, and one figure of the results (docs/python.md).

    PYTHONPATH=build/python /usr/bin/python3 examples/lab_chain.py [data_samples] [out.png]
"""
import pathlib
import sys

import matplotlib

matplotlib.use("Agg")  # a file, no display needed
import matplotlib.pyplot as plt
import numpy as np
import yaml

import chutelab

samples = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "data_samples")
figure_path = sys.argv[2] if len(sys.argv) > 2 else "lab_chain.png"

# 1. Cameras from the dot plate photographed at four heights (heights.txt: z in m, image).
plates = samples / "plates"
heights = [line.split() for line in (plates / "heights.txt").read_text().splitlines()]
cameras = []
for name in ("cam1", "cam2", "cam3"):
    images = {float(z): str(plates / name / image) for z, image in heights}
    camera = chutelab.calibrate_plates(str(plates / "plate.yaml"), images, name=name)
    print(camera)
    cameras.append(camera)

# 2. 3D-PTV on the tracer frames of the three cameras, and the bed height from the tracks
#    (the bedheight section of the sample configuration, as keyword arguments).
frames = [str(samples / "ptv" / name / "*.png") for name in ("cam1", "cam2", "cam3")]
result = chutelab.ptv(cameras, frames)
tracks = result.tracks
print(f"ptv: {tracks.track_count} tracks, {len(tracks)} track points")
bed_options = yaml.safe_load((samples / "configs" / "bedheight.yaml").read_text())["bedheight"]
bed = chutelab.bed_height(tracks, **bed_options)

# 3. PIV on the surface pairs (the paper's scheme), time-averaged; px/pair to m/s with the
#    recording's geometry.
geometry = yaml.safe_load((samples / "piv" / "geometry.yaml").read_text())
piv = chutelab.piv_sequence(str(samples / "piv" / "frame_%05d.png"), pairing="ab")
scale = 1.0 / (geometry["px_per_m"] * geometry["dt_s"])
print(f"piv: {len(piv.fields)} pairs, mean |u| {scale * np.abs(piv.mean_u).mean():.3f} m/s")

# 4. One figure: the mean surface field, the tracks seen from above, the bed height profile.
fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
x, y = np.meshgrid(piv.x, piv.y)
speed = scale * np.hypot(piv.mean_u, piv.mean_v)
axes[0].quiver(x, y, piv.mean_u, -piv.mean_v, speed, cmap="viridis")
axes[0].set(title="PIV: mean surface displacement", xlabel="x (px)", ylabel="y (px)",
            aspect="equal")
axes[0].invert_yaxis()
axes[1].scatter(tracks.x, tracks.y, s=0.5, c=tracks.z, cmap="viridis")
axes[1].set(title="PTV: track points (plate frame)", xlabel="X (m)", ylabel="Y (m)",
            aspect="equal")
valid = bed.profile_valid.astype(bool)
axes[2].plot(bed.z[valid], 1000 * bed.profile[valid], "o-")
axes[2].set(title="Bed height at the chute centre", xlabel="z (m)", ylabel="height (mm)")
fig.tight_layout()
fig.savefig(figure_path, dpi=120)
print(f"figure: {figure_path}")
