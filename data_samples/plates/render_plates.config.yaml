# effective configuration written by chutelab 0.1.0
render_plates:
  plate:
    rows: 21
    cols: 21
    pitch_m: 0.0050000000000000001
    dot_diameter_m: 0.0011999999999999999
    origin:
      - -0.050000000000000003
      - -0.050000000000000003
  heights_m:
    - 0
    - 0.01
    - 0.02
    - 0.029999999999999999
  image:
    blur_sigma_px: 0.80000000000000004
    noise: 0.01
    vignetting: 0
    gradient: 0
    bit_depth: 8
