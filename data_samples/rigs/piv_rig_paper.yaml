# A PIV camera for the paper's set-up (data_samples/scenes/shirsath2015.yaml, chute z from -0.1
# to 0.8 m): the field of view covers z = -0.097 to 0.677 m, the paper's stations 0 to 0.6 m
# with a margin, and the chute's 7 cm width, from 1.5 m above the centreline at z = 0.29 m,
# looking straight down (along -y); image x runs downstream (+z). 2.2 px/mm at the bed surface
# as in the bundled rig (3 mm beads at ~6.6 px).
# Use: chutelab render dem --run paper.h5 --out DIR --set render_dem.piv.rig=<this file>
cameras:
  - name: piv_paper
    image_size: [1720, 160]
    focal_px: 3280
    eye: [0.0, 1.5, 0.29]
    target: [0.0, 0.01, 0.29]
    up: [1, 0, 0]
