# The feed station at 4 rpm (docs/validation.md, "What the feed station shows"): LIGGGHTS as the
# report's DEM and chutelab's runs as peers, each removing one more difference between the codes:
# the same contact law (seed 1, our feed: a blocked sphere placed later), then LIGGGHTS's feed as
# well (the lattice without jitter, blocked spheres dropped), then LIGGGHTS's integrator as well
# (velocity Verlet); and our default law, seed 1. Made by ./make (PEER_REMOVAL_RATES).
#   chutelab compare --config data_samples/paper/liggghts/feed_station_rpm4.yaml --out report/
compare:
  runs:
    - {rpm: 4, piv: ../rpm4/piv.h5, piv_geometry: ../rpm4/geometry.yaml, bed: ../rpm4/bed.h5,
       dem: liggghts_rpm4.h5,
       peers: [{name: "chutelab, LIGGGHTS's law", dem: chutelab_spring_cap_rpm4.h5},
               {name: "chutelab, law and feed", dem: chutelab_spring_cap_liggghts_feed_rpm4.h5},
               {name: "chutelab, law, feed and integrator",
                dem: chutelab_spring_cap_liggghts_feed_verlet_rpm4.h5},
               {name: "chutelab, default law", dem: ../rpm4/dem.h5}]}
  stations: [0, 0.2, 0.4, 0.6]
  profile: {half_width: 0.035, spacing: 0.0025}
  bed: {band_centre: 0, band_width: 0.005, spacing: 0.005}
  alignment: {shift: 0, axis_tolerance: 0.002}
  experiment: {axis_z: -0.035}
  tolerances:
    k_sigma: 2
    streamwise: {nrms_max: 0.15, rms_abs_max: 0.05}
    spanwise: {nrms_max: 0.3, rms_abs_max: 0.05}
    bed_height: {nrms_max: 0.15, rms_abs_max: 0.0015}
  report: {title: "The feed station at 4 rpm: LIGGGHTS against chutelab with one difference removed at a time"}
