# effective configuration written by chutelab 0.1.0
render_dem:
  piv:
    enabled: true
    pairs: 24
    dt_s: 0.002
    first_time_s: -1
    surface_y_m: -1
    truth_grid:
      window_px: 16
      step_px: 16
    rig: rigs/piv_rig.yaml
    render:
      light_towards:
        - 0.29999999999999999
        - 1
        - -0.20000000000000001
      ambient: 0.14999999999999999
      diffuse: 0.65000000000000002
      specular: 0.5
      shininess: 60
      bead_albedo: 0.75
      tracer_albedo: 1
      bulk_dimming: 1
      colour: false
      bead_rgb:
        - 0.75
        - 0.75
        - 0.75
      tracer_rgb:
        - 0.14999999999999999
        - 0.29999999999999999
        - 0.90000000000000002
      bayer: none
      wall:
        enabled: true
        radius_m: 0.035000000000000003
        z_min_m: -0.14999999999999999
        z_max_m: 0.14999999999999999
        albedo: 0.25
      exposure_s: 0.0001
      blur_samples: 2
      supersample: 3
      defocus_sigma_px: 0
      vignetting: 0
      noise_sigma: 0.01
      full_scale: 1
      bit_depth: 8
      seed: 1
  ptv:
    enabled: true
    rig: rigs/ptv_rig.yaml
    world: plate
    plate_z_m: 0
    frames: 300
    first_time_s: -1
    margin_px: 3
    image:
      sigma_px: 0.69999999999999996
      peak: 160
      background: 10
      noise_std: 0.20000000000000001
      bit_depth: 8
  beads:
    enabled: true
    rig: rigs/ptv_rig.yaml
    world: plate
    plate_z_m: 0
    frames: 10
    tracer_fraction: 0
    render:
      light_towards:
        - 0.29999999999999999
        - 1
        - -0.20000000000000001
      ambient: 0.14999999999999999
      diffuse: 0.65000000000000002
      specular: 0.5
      shininess: 60
      bead_albedo: 0.75
      tracer_albedo: 1
      bulk_dimming: 1
      colour: true
      bead_rgb:
        - 0.75
        - 0.75
        - 0.75
      tracer_rgb:
        - 0.14999999999999999
        - 0.29999999999999999
        - 0.90000000000000002
      bayer: none
      wall:
        enabled: true
        radius_m: 0.035000000000000003
        z_min_m: -0.10000000000000001
        z_max_m: 1
        albedo: 0.25
      exposure_s: 0
      blur_samples: 1
      supersample: 2
      defocus_sigma_px: 0
      vignetting: 0
      noise_sigma: 0.01
      full_scale: 1
      bit_depth: 8
      seed: 1
