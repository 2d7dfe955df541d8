# PIV geometry of these frames (chutelab render dem). Image coordinates: origin at the
# centre of the top-left pixel, x right, y down. Chute (z, x) in metres on the plane
# y = surface_y_m:  z = a x_px + b y_px + c,  x = d x_px + e y_px + f.
# Frames pair as ab: pair k = frames 2k, 2k+1, dt_s apart, centred on the DEM
# snapshot at time snapshot_times_s[k].
px_per_m: 2221.94831
dt_s: 0.001
surface_y_m: 0.023818042
image_size: [1720, 160]
chute_from_image:
  z: [0.000450055474995, -1.02069993711e-19, -0.096822680758]
  x: [1.29596739097e-20, -0.000450055474995, 0.0357794102621]
affine_rms_m: 2.02e-16
snapshot_times_s: [1.24, 1.28, 1.32, 1.36, 1.4, 1.44, 1.48, 1.52, 1.56, 1.6, 1.64, 1.68, 1.72, 1.76, 1.8, 1.84, 1.88, 1.92, 1.96, 2, 2.04, 2.08, 2.12, 2.132]
# measured: DEM path vs straight line over dt, RMS 0.0203 px, max 0.3465 px
