# Shirsath et al. (2015), Table 1: the computational conditions of the rotating chute.
#   chute length 0.9 m, inclination 25 deg, diameter 7 cm (radius 0.035 m); glass spheres
#   d = 3 mm, rho = 2550 kg/m^3; e_n,pp = e_n,pw = 0.97, e_t,pp = e_t,pw = 0.33;
#   mu_pp = 0.12, mu_pw = 0.22; mass flow rate 2.9 kg/s; averaging cells 28 x 20 x 150;
#   T = 6.0 s, dt = 2.5e-6 s. The rotation axis cuts the bottom 0.035 m before the origin.
# rpm is the parameter: 0, 4, 8 or 16 (chutelab dem ... --set dem.rpm=16).
# k_n = 7e4 N/m is the stiffness of the peer benchmark (t_c / dt = 20.2 particle-particle).
dem:
  rpm: 0
  dt: 2.5e-6
  integrator: symplectic_euler
  skin: 3.0e-4
  chute:
    radius: 0.035
    inclination_deg: 25
    z_start: -0.1
    z_outlet: 0.8
    z_axis: -0.035
  particles:
    diameter: 3.0e-3
    density: 2550
  contact:
    particle_particle: {k_n: 7.0e4, e_n: 0.97, e_t: 0.33, mu: 0.12}
    particle_wall: {k_n: 7.0e4, e_n: 0.97, e_t: 0.33, mu: 0.22}
  feed:
    mass_rate: 2.9
    x_min: -0.03
    x_max: 0.03
    y_min: 0.002
    y_max: 0.034
    z: -0.095
    velocity: [0, 0, 1.2]  # not in the paper; 2.9 kg/s through this rectangle needs >= 1.16 m/s
    tracer_fraction: 0.005
  run:
    end_time: 6.0
    stop_when_steady: false
    average_time: 1.0
    sample_interval: 0.002
    snapshot_interval: 0.5
    checkpoint_interval: 0.5
  fields: {nx: 28, ny: 20, nz: 150}
