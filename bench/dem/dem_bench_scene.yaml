# ../shared/dem_bench as a chutelab scene, for `chutelab dem import` of its LAMMPS and LIGGGHTS
# dumps: the periodic slice (z from 0 to 0.2394 m) of the paper's chute at 0 rpm, no feed.
# The dumps are in LAMMPS's frame (chute bottom towards -x): give import.axes [-y, x, z] and
# import.offset [0, 0.035, 0] (chute x = -y, chute y = x + R).
dem:
  rpm: 0
  dt: 2.5e-6
  chute: {radius: 0.035, inclination_deg: 25, z_start: 0.0, z_outlet: 0.2394, z_axis: -0.035}
  particles: {diameter: 3.0e-3, density: 2550}
  feed: {mass_rate: 0}
  run: {snapshot_interval: 0}
  fields: {nx: 28, ny: 20, nz: 40}
import:
  axes: [-y, x, z]
  offset: [0, 0.035, 0]
