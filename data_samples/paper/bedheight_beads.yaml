# Bed height from the bead recordings' tracks (paper/make_beads): paper/bedheight.yaml's frame
# and station, on the DEM's 2.5 mm columns (28 across the chute's 70 mm) up to the rim: the
# 16 rpm surface slopes 0.6 across, and a column's half-maximum height depends on its width
# (bench/RESULTS.md, issue 29's bound case). The cameras see only the top layers: the height is
# the mean of the centres seen by all three cameras within a bead diameter of it (a pair is most
# often a tracer partly hidden deeper down) plus the rig's step, 0.30 d, measured on the 1 s
# 0 rpm recording (bench/RESULTS.md, "Bead recordings of 1 s at four rates"); solid_fraction's
# half maximum sits 0.6-0.9 mm high on these recordings.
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
  estimator: top_centres
  top_window_d: 1.0
  surface_step_d: 0.30
  top_min_cameras: 3
  particle_diameter_m: 3.0e-3
