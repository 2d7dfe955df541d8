# The paper-scale experiment (data_samples/make --paper): a run of scenes/shirsath2015.yaml seen
# by the paper's PIV camera (rigs/piv_rig_paper.yaml: z = -0.1 to 0.68 m, the whole width, from
# 1.5 m above) and by the three PTV cameras of rigs/ptv_rig.yaml with their dot plate at the
# station z = 0.4 m (ptv.plate_z_m). Paths are relative to data_samples/.
render_dem:
  piv:
    rig: rigs/piv_rig_paper.yaml
    pairs: 24                 # the last 24 snapshots (dem.run.snapshot_interval 0.04 s): 0.96 s
    dt_s: 0.001               # 2.4 m/s at 2.2 px/mm: 5.3 px between the frames of a pair
    truth_grid: {window_px: 16, step_px: 16}
    render: {supersample: 3, noise_sigma: 0.01, exposure_s: 0.0001, blur_samples: 2,
             wall: {z_min_m: -0.15, z_max_m: 0.85}}
  ptv:
    rig: rigs/ptv_rig.yaml
    world: plate
    plate_z_m: 0.4
    frames: 2000              # the last 1 s at 2000 fps (dem.run.tracer_interval 5e-4 s)
    image: {noise_std: 0.2}
