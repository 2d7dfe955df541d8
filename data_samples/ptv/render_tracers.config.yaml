# effective configuration written by chutelab 0.1.0
render_tracers:
  flow:
    radius_m: 0.035000000000000003
    surface_height_m: 0.02
    surface_slope: -0.01
    surface_speed_m_s: 1
    drift_m_s: 0.029999999999999999
  tracers:
    box_min:
      - -0.02
      - 0
      - -0.02
    box_max:
      - 0.02
      - 0.029999999999999999
      - 0.02
    count: 150
    frames: 40
    dt_s: 0.00050000000000000001
    seed: 1
  image:
    sigma_px: 0.69999999999999996
    peak: 160
    background: 10
    noise_std: 1
    bit_depth: 8
  world: plate
