name: cam2
kind: soloff
image_size: [640, 480]
world_unit: m
soloff:
  orders: [1, 1, 1]
  world_centre: [0, 0, 0]
  world_scale: [0.05, 0.05, 0.01]
  coefficients_x: [320, 300, 0, 5]
  coefficients_y: [240, 0, 300, 3]
volume:
  min: [-0.05, -0.05, -0.01]
  max: [0.05, 0.05, 0.01]
fit: {point_count: 40, outlier_count: 1, rms_px: 0.1, max_px: 0.3, condition_number: 10}
provenance:
  kind: camera
  program: chutelab
  program_version: 0.1.0
  created: 2026-12-16T00:00:00Z
  inputs: [points.txt]
  config: |
    calibration: {model: soloff}
