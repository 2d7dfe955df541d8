# Validation of the bundled samples (data_samples/): the products that scripts/run_chain writes
# into its output folder, against its DEM simulation of the sample scene (scenes/lab.yaml,
# 16 rpm, a 0.3 m chute).
#   chutelab compare --config compare/examples/validation_samples.yaml --inputs OUT \
#     --samples data_samples --out OUT/report
# Relative paths resolve against --inputs (the run_chain output folder); ${samples_dir} is
# --samples. One rate only: the rate-to-rate findings of the paper are reported as not
# applicable.
compare:
  runs:
    - rpm: 16
      piv: piv.h5
      piv_geometry: ${samples_dir}/piv/geometry.yaml   # written by chutelab render dem
      bed: bed.h5
      dem: dem.h5
  extra_inputs: [cam1.yaml, cam2.yaml, cam3.yaml, tracks.h5]
  # Inside the PIV view (chute z in [-0.145, 0.145]) and the DEM chute (default: the paper's
  # 0, 0.2, 0.4, 0.6 m, beyond these short chutes). The PTV bed height covers z in [-0.03, 0.03].
  stations: [-0.1, -0.05, 0.0, 0.05]
  profile: {half_width: 0.035, spacing: 0.0025}
  bed: {band_centre: 0, band_width: 0.005, spacing: 0.005}
  # The samples are rendered in the DEM's own chute frame and only one rate is bundled: the
  # automatic shift (fitted on the lowest rate) has no non-rotating case to fit here, and over
  # the 6 cm PTV section the developing flow leaves it ill-posed (it lands 1.7 cm off), so the
  # shift is given. The large set (data_samples/make --large: 0/4/8/16 rpm) uses shift: auto.
  alignment: {shift: 0}
  experiment: {axis_z: -0.035}      # the rendering places the table axis where the DEM has it
  tolerances:
    k_sigma: 2
    streamwise: {nrms_max: 0.15, rms_abs_max: 0.05}
    spanwise: {nrms_max: 0.3, rms_abs_max: 0.05}
    bed_height: {nrms_max: 0.15, rms_abs_max: 0.0015}
  report: {title: "chutelab validation: bundled samples"}
