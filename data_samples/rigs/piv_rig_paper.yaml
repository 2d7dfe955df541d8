# A PIV camera for the paper's set-up (data_samples/scenes/shirsath2015.yaml, chute z from -0.1
# to 0.8 m): the field of view covers the first 0.7 m of chute (z = -0.1 to 0.6 m) and its 7 cm
# width, from 1.5 m above the centreline at z = 0.25 m, looking straight down (along -y); image x runs
# downstream (+z). 2.2 px/mm at the bed surface as in the bundled rig (3 mm beads at ~6.6 px).
# Use: chutelab render dem --run paper.h5 --out DIR --set render_dem.piv.rig=<this file>
cameras:
  - name: piv_paper
    image_size: [1540, 160]
    focal_px: 3280
    eye: [0.0, 1.5, 0.25]
    target: [0.0, 0.01, 0.25]
    up: [1, 0, 0]
