# effective configuration written by chutelab 0.1.0
bedheight:
  z_range_m:
    - 0.37
    - 0.42999999999999999
  z_cells: 12
  x_range_m:
    - -0.035000000000000003
    - 0.035000000000000003
  x_cells: 28
  y_range_m:
    - 0
    - 0.035000000000000003
  y_cells: 20
  smoothing_sigma_m: 0.0050000000000000001
  band_centre_m: 0
  band_width_m: 0.01
  max_fill_gap_m: 0.01
  min_tracks_per_column: 3
  particle_diameter_m: 0.0030000000000000001
  top_window_d: 1
  surface_step_d: 0.29999999999999999
  top_min_cameras: 3
  estimator: top_centres
  chute_from_world:
    x: X
    y: Z
    z: -Y
    offset_m:
      - 0
      - 0
      - 0.40000000000000002
