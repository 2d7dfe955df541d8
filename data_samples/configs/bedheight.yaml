# Bed height from the PTV tracks of data_samples/ptv: the tracks are in the plate frame of the
# calibrated cameras (X = chute x, Y = -chute z, Z = chute y); the grid is in the chute frame
# over the PTV section.
bedheight:
  chute_from_world: {x: X, y: Z, z: -Y}
  z_range_m: [-0.03, 0.03]
  z_cells: 12
  x_range_m: [-0.035, 0.035]
  x_cells: 14
  y_range_m: [0.0, 0.03]
  y_cells: 20
  smoothing_sigma_m: 0.005
  band_centre_m: 0.0
  band_width_m: 0.01
  min_tracks_per_column: 3
  # The DEM's definition (half-maximum of the solid fraction, each bead's volume spread over its
  # height), so that the product compares with the DEM's fields/bed_height.
  estimator: solid_fraction
  particle_diameter_m: 3.0e-3
