# The synthetic lab's scene (data_samples/make renders it): the small scene's chute lengthened
# to 0.3 m (z from -0.15 to 0.15) so that the PTV section (chute z in [-0.03, 0.03], the plate
# frame's origin) lies in developed flow, 16 rpm; every 5th particle is a tracer, sampled at the
# PTV cameras' 2000 fps; snapshots every 4 ms for the PIV pairs; every particle of the PTV section
# for 5 ms at 2000 fps (run.view) for the coloured-bead recording.
# Run: chutelab dem --config data_samples/scenes/lab.yaml --out lab.h5
dem:
  rpm: 16
  integrator: symplectic_euler
  chute:
    radius: 0.035
    inclination_deg: 25
    z_start: -0.15
    z_outlet: 0.15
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
    z: -0.145
    velocity: [0, 0, 1.0]
    tracer_fraction: 0.2
  run:
    end_time: 0.45
    average_time: 0.1
    sample_interval: 0.002
    tracer_interval: 0.0005
    snapshot_interval: 0.004
    view: {interval: 0.0005, duration: 0.005, box_min: [-0.035, 0, -0.03],
           box_max: [0.035, 0.035, 0.03]}
  fields: {nx: 28, ny: 20, nz: 60}
