# Every bead of a DEM run's view frames, rendered in colour (chutelab render dem): frame f of every
# camera is view frame f. World frame of rig.yaml and truth_tracks.csv (share_<camera>: the
# share of the tracer's disc the camera sees):
world: plate
plate_z_m: 0
frames: 10
first_time_s: 0.351673843
frame_dt_s: 0.000499536709
bead_diameter_m: 0.003
bead_rgb: [0.75, 0.75, 0.75]
tracer_rgb: [0.15, 0.3, 0.9]
bayer: none
