# The synthetic lab: data_samples/scenes/lab.yaml seen by the PIV camera (rigs/piv_rig.yaml,
# straight down over the chute) and the three PTV cameras (rigs/ptv_rig.yaml, plate frame): the
# tracers as point-like spots (ptv/, the fluid-PTV kind of recording) and every bead in colour,
# the run's tracers blue (beads/, the paper's kind: 10 frames, 15 MB).
render_dem:
  piv:
    rig: rigs/piv_rig.yaml
    pairs: 24
    dt_s: 0.002
    truth_grid: {window_px: 16, step_px: 16}
    render: {supersample: 3, noise_sigma: 0.01, exposure_s: 0.0001, blur_samples: 2,
             wall: {z_min_m: -0.15, z_max_m: 0.15}}
  ptv:
    rig: rigs/ptv_rig.yaml
    world: plate
    frames: 300
    image: {noise_std: 0.2}
  beads:
    enabled: true
    rig: rigs/ptv_rig.yaml
    world: plate
    frames: 10
