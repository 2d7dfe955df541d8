# Tracers in a 4 x 3 x 4 cm section of the chute flow at 2000 fps, drawn in the plate frame
# of data_samples/rigs/ptv_rig.yaml.
render_tracers:
  world: plate
  tracers: {count: 150, frames: 40, dt_s: 0.0005, seed: 1}
  image: {noise_std: 1.0}
