# Surface image pairs of the chute: densely packed 6 px beads moving 3 px per pair downstream
# (image x) with a gentle shear across (image y), 2 % sensor noise.
render_piv:
  kind: granular
  pairs: 6
  truth_step_px: 8
  flow: {kind: shear, u_px: 3.0, v_px: 0.5, shear_rate: 0.01, y0_px: 128}
  image: {width: 256, height: 256, noise_std: 0.02, bead_diameter_min_px: 6, bead_diameter_max_px: 6}
