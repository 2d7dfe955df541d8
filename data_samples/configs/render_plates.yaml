# A 21 x 21 dot plate (5 mm pitch) at four heights spanning the PTV volume.
render_plates:
  heights_m: [0.0, 0.01, 0.02, 0.03]
  image: {blur_sigma_px: 0.8, noise: 0.01}
