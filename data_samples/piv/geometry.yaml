# PIV geometry of these frames (chutelab render dem). Image coordinates: origin at the
# centre of the top-left pixel, x right, y down. Chute (z, x) in metres on the plane
# y = surface_y_m:  z = a x_px + b y_px + c,  x = d x_px + e y_px + f.
# Frames pair as ab: pair k = frames 2k, 2k+1, dt_s apart, centred on the DEM
# snapshot at time snapshot_times_s[k].
px_per_m: 2215.28241
dt_s: 0.002
surface_y_m: 0.0068986274
image_size: [640, 160]
image_to_chute:
  z: [0.00045140971482, 0, -0.144225403885]
  x: [1.74316740616e-20, -0.00045140971482, 0.0358870723282]
affine_rms_m: 4.63e-17
snapshot_times_s: [0.360091, 0.364092, 0.368093, 0.372094, 0.376095, 0.380096, 0.384097, 0.388098, 0.392099, 0.3961, 0.400101, 0.404102, 0.408103, 0.412104, 0.416105, 0.420106, 0.424107, 0.428108, 0.432109, 0.43611, 0.440111, 0.444112, 0.448113, 0.449998]
# measured: DEM path vs straight line over dt, RMS 0.0733 px, max 0.6450 px
