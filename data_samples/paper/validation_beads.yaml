# The four-rate validation report with the PTV bed height measured on the paper's kind of
# recording (paper/make_beads: every bead in view, 5 % of them blue, tracers found by colour and
# triangulated as sphere centres) in place of validation.yaml's point-spot recording; the PIV and
# the seed-1 DEM runs are validation.yaml's.
#   chutelab compare --config data_samples/paper/validation_beads.yaml --out report/ [--check]
# Relative paths resolve against this file's folder. The streamwise shift is fitted on the
# 0 rpm rate; the truth is 0 (both sides are the same chute frame).
compare:
  runs:
    - {rpm: 0, piv: rpm0/piv.h5, piv_geometry: rpm0/geometry.yaml, bed: rpm0/bed_beads.h5, dem: rpm0/dem.h5}
    - {rpm: 4, piv: rpm4/piv.h5, piv_geometry: rpm4/geometry.yaml, bed: rpm4/bed_beads.h5, dem: rpm4/dem.h5}
    - {rpm: 8, piv: rpm8/piv.h5, piv_geometry: rpm8/geometry.yaml, bed: rpm8/bed_beads.h5, dem: rpm8/dem.h5}
    - {rpm: 16, piv: rpm16/piv.h5, piv_geometry: rpm16/geometry.yaml, bed: rpm16/bed_beads.h5, dem: rpm16/dem.h5}
  stations: [0, 0.2, 0.4, 0.6]
  profile: {half_width: 0.035, spacing: 0.0025}
  bed: {band_centre: 0, band_width: 0.005, spacing: 0.005}
  # The shift is found within 2 mm (issue 20's bound), so the axis is checked to 2 mm.
  alignment: {shift: auto, weighting: uncertainty, axis_tolerance: 0.002}
  experiment: {axis_z: -0.035}
  tolerances:
    k_sigma: 2
    streamwise: {nrms_max: 0.15, rms_abs_max: 0.05}
    spanwise: {nrms_max: 0.3, rms_abs_max: 0.05}
    bed_height: {nrms_max: 0.15, rms_abs_max: 0.0015}
  report: {title: "chutelab validation: the paper's chute at 0, 4, 8 and 16 rpm, PTV on bead recordings"}
