# LIGGGHTS (its own tangential law) beside chutelab's default law (the seed-1 runs of the paper
# set, ../rpmN/dem.h5), made by ./make: what the contact law changes. Peers: LIGGGHTS, and
# chutelab with LIGGGHTS's law (history_spring_cap, seed 1).
#   chutelab compare --config data_samples/paper/liggghts/validation_default_law_four_rates.yaml --out report/
# The four rates of the paper; validation_default_law.yaml holds 0 and 16 rpm, which the suite
# checks point by point (docs/validation.md, "LIGGGHTS beside chutelab": what differs at 4 and 8 rpm).
compare:
  runs:
    - {rpm: 0, piv: ../rpm0/piv.h5, piv_geometry: ../rpm0/geometry.yaml, bed: ../rpm0/bed.h5,
       dem: ../rpm0/dem.h5,
       peers: [{name: LIGGGHTS, dem: liggghts_rpm0.h5},
               {name: chutelab history_spring_cap, dem: chutelab_spring_cap_rpm0.h5}]}
    - {rpm: 4, piv: ../rpm4/piv.h5, piv_geometry: ../rpm4/geometry.yaml, bed: ../rpm4/bed.h5,
       dem: ../rpm4/dem.h5,
       peers: [{name: LIGGGHTS, dem: liggghts_rpm4.h5},
               {name: chutelab history_spring_cap, dem: chutelab_spring_cap_rpm4.h5}]}
    - {rpm: 8, piv: ../rpm8/piv.h5, piv_geometry: ../rpm8/geometry.yaml, bed: ../rpm8/bed.h5,
       dem: ../rpm8/dem.h5,
       peers: [{name: LIGGGHTS, dem: liggghts_rpm8.h5},
               {name: chutelab history_spring_cap, dem: chutelab_spring_cap_rpm8.h5}]}
    - {rpm: 16, piv: ../rpm16/piv.h5, piv_geometry: ../rpm16/geometry.yaml, bed: ../rpm16/bed.h5,
       dem: ../rpm16/dem.h5,
       peers: [{name: LIGGGHTS, dem: liggghts_rpm16.h5},
               {name: chutelab history_spring_cap, dem: chutelab_spring_cap_rpm16.h5}]}
  stations: [0, 0.2, 0.4, 0.6]
  profile: {half_width: 0.035, spacing: 0.0025}
  bed: {band_centre: 0, band_width: 0.005, spacing: 0.005}
  # Both sides are in one chute frame by construction (the paper set fits 1.4 mm against a truth
  # of 0 with `shift: auto`): the codes are compared at the same points, the shift given.
  alignment: {shift: 0, axis_tolerance: 0.002}
  experiment: {axis_z: -0.035}
  tolerances:
    k_sigma: 2
    streamwise: {nrms_max: 0.15, rms_abs_max: 0.05}
    spanwise: {nrms_max: 0.3, rms_abs_max: 0.05}
    bed_height: {nrms_max: 0.15, rms_abs_max: 0.0015}
  report: {title: "LIGGGHTS beside chutelab's default contact law"}
