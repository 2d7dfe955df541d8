# camera rig (chute frame, metres) written by chutelab
cameras:
  - name: piv
    image_size: [640, 160]
    focal_px: 2200
    eye: [0, 1, 0]
    target: [0, 0.01, 0]
    up: [1, 0, 0]
    distortion: {k1: 0, k2: 0, k3: 0, p1: 0, p2: 0}
