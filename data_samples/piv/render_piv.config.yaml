# effective configuration written by chutelab 0.1.0
render_piv:
  kind: granular
  pairs: 6
  truth_step_px: 8
  flow:
    kind: shear
    u_px: 3
    v_px: 0.5
    shear_rate: 0.01
    amplitude_px: 0
    wavelength_px: 64
    peak_px: 0
    core_radius_px: 40
    x0_px: 0
    y0_px: 128
  image:
    width: 256
    height: 256
    bit_depth: 8
    seed: 1
    noise_std: 0.02
    bead_diameter_min_px: 6
    bead_diameter_max_px: 6
    particle_diameter_px: 2.5
    particle_density_ppp: 0.050000000000000003
