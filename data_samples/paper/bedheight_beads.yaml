# Bed height from the bead recordings' tracks (paper/make_beads): paper/bedheight.yaml's frame
# and station, on the DEM's 2.5 mm columns (28 across the chute's 70 mm) up to the rim: the
# 16 rpm surface slopes 0.6 across, and a column's half-maximum height depends on its width
# (bench/RESULTS.md, issue 29's bound case). The cameras see only the top layers, and
# `estimator: top_centres` with `top_window_d: 1.0, surface_step_d: 0.31` (the step measured on
# the 0 rpm recording; bench/RESULTS.md, "Bed height from the centres the cameras see") removes
# the +0.6-0.9 mm this estimator leaves. The products here are still solid_fraction's: the switch
# comes with the next paper/make_beads run of all four rates.
bedheight:
  chute_from_world: {x: X, y: Z, z: -Y, offset_m: [0, 0, 0.4]}
  z_range_m: [0.37, 0.43]
  z_cells: 12
  x_range_m: [-0.035, 0.035]
  x_cells: 28
  y_range_m: [0.0, 0.035]
  y_cells: 20
  smoothing_sigma_m: 0.005
  band_centre_m: 0.0
  band_width_m: 0.01
  min_tracks_per_column: 3
  estimator: solid_fraction
  particle_diameter_m: 3.0e-3
