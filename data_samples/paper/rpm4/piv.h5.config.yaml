# effective configuration written by chutelab 0.1.0
piv:
  passes:
    - window: 32
      overlap: 0.5
      iterations: 1
    - window: 16
      overlap: 0
      iterations: 3
  tolerance_px: 0.002
  subpixel: gaussian
  interpolation: bspline7
  normalised: false
  smooth_predictor: true
  freeze_within_noise: true
  initial_search: true
  min_mask_fraction: 0.5
  validation:
    median_test: true
    median_threshold: 2
    median_epsilon: 0.10000000000000001
    min_peak_ratio: 1
    u_min: 0
    u_max: 0
    v_min: 0
    v_max: 0
    replace_iterations: 10
  px_per_m: 2222.1414500000001
  dt_s: 0.001
  mask: ""
  ensemble: false
  average:
    include_replaced: false
  openpiv_coordinates: image
  sequence:
    pattern: /work/out/paper/rpm4/render/piv/frame_%05d.png
    pairing: ab
    first: 0
    last: -1
