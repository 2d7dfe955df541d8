# Bed height from the PTV tracks of the paper-scale experiment: the cameras are calibrated on the
# dot plate placed at the station z = 0.4 m (render_dem.yaml: ptv.plate_z_m), so the plate frame
# maps to the chute frame as X = x, Z = y, -Y = z - 0.4 m.
bedheight:
  chute_from_world: {x: X, y: Z, z: -Y, offset_m: [0, 0, 0.4]}
  z_range_m: [0.37, 0.43]
  z_cells: 12
  x_range_m: [-0.035, 0.035]
  x_cells: 14
  y_range_m: [0.0, 0.03]
  y_cells: 20
  smoothing_sigma_m: 0.005
  band_centre_m: 0.0
  band_width_m: 0.01
  min_tracks_per_column: 3
  estimator: solid_fraction
  particle_diameter_m: 3.0e-3
