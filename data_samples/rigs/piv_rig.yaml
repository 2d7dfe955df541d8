# The PIV camera of the synthetic lab, in the chute frame (metres): 1 m above the chute's
# centreline at z = 0, looking straight down (along -y); image x runs downstream (+z), image y
# across towards -x. 2.2 px/mm at the bed surface, so 3 mm beads image at ~6.6 px.
cameras:
  - name: piv
    image_size: [640, 160]
    focal_px: 2200
    eye: [0.0, 1.0, 0.0]
    target: [0.0, 0.01, 0.0]
    up: [1, 0, 0]
