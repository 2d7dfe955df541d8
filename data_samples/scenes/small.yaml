# A small rotating-chute scene that runs in well under a minute on one core: a 0.25 m chute fed
# at 0.3 kg/s with a soft spring (overlap target 2 % d at 2 m/s, dt = t_c / 20), 16 rpm.
# Run: chutelab dem --config data_samples/scenes/small.yaml --out small.h5
dem:
  rpm: 16
  integrator: symplectic_euler
  chute:
    radius: 0.035
    inclination_deg: 25
    z_start: -0.05
    z_outlet: 0.2
    z_axis: -0.035
  particles:
    diameter: 3.0e-3
    density: 2550
  contact:
    particle_particle: {e_n: 0.97, e_t: 0.33, mu: 0.12}
    particle_wall: {e_n: 0.97, e_t: 0.33, mu: 0.22}
  stiffness:
    max_overlap: 0.02
    impact_speed: 2.0
    steps_per_contact: 20
  feed:
    mass_rate: 0.3
    x_min: -0.012
    x_max: 0.012
    y_min: 0.002
    y_max: 0.014
    z: -0.045
    velocity: [0, 0, 1.0]
    tracer_fraction: 0.02
  run:
    end_time: 0.3
    average_time: 0.1
    sample_interval: 0.002
    snapshot_interval: 0.1
  fields: {nx: 28, ny: 20, nz: 50}
