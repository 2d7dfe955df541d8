# Three PTV cameras above a 4 x 3 x 4 cm volume of the chute (chute frame, metres: x across,
# y up from the chute bottom, z downstream), oblique views 120 degrees apart.
cameras:
  - name: cam1
    image_size: [512, 512]
    focal_px: 2200
    eye: [0.0, 0.24, -0.10]
    target: [0.0, 0.015, 0.0]
    up: [0, 0, 1]
    distortion: {k1: -0.04, k2: 0.0, k3: 0.0, p1: 0.0, p2: 0.0}
  - name: cam2
    image_size: [512, 512]
    focal_px: 2200
    eye: [0.087, 0.24, 0.05]
    target: [0.0, 0.015, 0.0]
    up: [0, 0, 1]
    distortion: {k1: -0.03, k2: 0.0, k3: 0.0, p1: 0.0005, p2: 0.0}
  - name: cam3
    image_size: [512, 512]
    focal_px: 2200
    eye: [-0.087, 0.24, 0.05]
    target: [0.0, 0.015, 0.0]
    up: [0, 0, 1]
    distortion: {k1: -0.05, k2: 0.01, k3: 0.0, p1: 0.0, p2: -0.0004}
