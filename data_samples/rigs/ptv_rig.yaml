# Three PTV cameras above a 4 x 4 x 3 cm volume of the chute, oblique views 120 degrees apart.
# Coordinates (metres) are the plate frame in which the cameras are calibrated: the dot plate is
# imaged at heights Z; X = chute x (across), Y = -chute z (upstream), Z = chute y (up).
cameras:
  - name: cam1
    image_size: [512, 512]
    focal_px: 2200
    eye: [0.0, -0.10, 0.24]
    target: [0.0, 0.0, 0.015]
    up: [0, 1, 0]
    distortion: {k1: -0.04, k2: 0.0, k3: 0.0, p1: 0.0, p2: 0.0}
  - name: cam2
    image_size: [512, 512]
    focal_px: 2200
    eye: [0.087, 0.05, 0.24]
    target: [0.0, 0.0, 0.015]
    up: [0, 1, 0]
    distortion: {k1: -0.03, k2: 0.0, k3: 0.0, p1: 0.0005, p2: 0.0}
  - name: cam3
    image_size: [512, 512]
    focal_px: 2200
    eye: [-0.087, 0.05, 0.24]
    target: [0.0, 0.0, 0.015]
    up: [0, 1, 0]
    distortion: {k1: -0.05, k2: 0.01, k3: 0.0, p1: 0.0, p2: -0.0004}
