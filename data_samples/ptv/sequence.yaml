# PTV sequence rendered from a DEM run (chutelab render dem): frame f of every camera
# is DEM tracer frame first_dem_frame + f. World frame of rig.yaml and truth_tracks.csv:
# plate: X = chute x, Y = -chute z, Z = chute y.
world: plate
frames: 300
first_dem_frame: 601
first_time_s: 0.300221562
frame_dt_s: 0.000499536709
