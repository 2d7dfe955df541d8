# chutelab camera model (docs/formats.md)
name: cam1
kind: pinhole
image_size: [640, 480]
world_unit: m
pinhole:
  fx: 1000
  fy: 1000
  cx: 319.5
  cy: 239.5
  k1: -0.05
  k2: 0.01
  k3: 0
  p1: 0.001
  p2: 0
  rotation_camera_from_world: [1, 0, 0, 0, 1, 0, 0, 0, 1]
  translation_camera_from_world: [0, 0, 0.5]
volume:
  min: [-0.05, -0.05, -0.01]
  max: [0.05, 0.05, 0.01]
fit:
  point_count: 100
  outlier_count: 0
  rms_px: 0.05
  max_px: 0.2
  condition_number: 1000
  planes:
    - {z_m: 0, count: 50, rms_px: 0.05, max_px: 0.2}
    - {z_m: 0.01, count: 50, rms_px: 0.05, max_px: 0.2}
