# The issue's command-line contract, end to end: chutelab ptv on three cameras, then chutelab
# bedheight on its tracks; CSV headers as documented; a missing frame exits 2 naming the frame.
execute_process(COMMAND ${WRITER} ${DIR} RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "write_ptv_sample failed: ${rc}")
endif()
execute_process(
  COMMAND ${CHUTELAB} ptv --camera ${DIR}/cam1.yaml --camera ${DIR}/cam2.yaml
          --camera ${DIR}/cam3.yaml --frames ${DIR}/cam1/%05d.tif --frames ${DIR}/cam2/%05d.tif
          --frames ${DIR}/cam3/%05d.tif --out ${DIR}/tracks.h5 --csv ${DIR}/tracks.csv
          --set ptv.detection.background_level=10
  RESULT_VARIABLE rc ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "chutelab ptv failed (${rc}): ${err}")
endif()
file(STRINGS ${DIR}/tracks.csv lines LIMIT_COUNT 2)
list(GET lines 0 header)
if(NOT header STREQUAL "id,frame,X,Y,Z")
  message(FATAL_ERROR "tracks.csv header is '${header}'")
endif()
list(LENGTH lines n)
if(n LESS 2)
  message(FATAL_ERROR "tracks.csv has no rows")
endif()
if(NOT EXISTS ${DIR}/tracks.h5.config.yaml)
  message(FATAL_ERROR "no effective configuration beside tracks.h5")
endif()
execute_process(
  COMMAND ${CHUTELAB} bedheight --tracks ${DIR}/tracks.h5 --out ${DIR}/bed.h5 --csv ${DIR}/bed.csv
          --set bedheight.min_tracks_per_column=1 --set "bedheight.z_range_m=[-0.01,0.01]"
          --set bedheight.z_cells=10 --set "bedheight.x_range_m=[-0.02,0.02]"
          --set "bedheight.y_range_m=[-0.02,0.02]" --set bedheight.band_width_m=0.04
  RESULT_VARIABLE rc ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "chutelab bedheight failed (${rc}): ${err}")
endif()
file(STRINGS ${DIR}/bed.csv lines LIMIT_COUNT 2)
list(GET lines 0 header)
if(NOT header STREQUAL "z,height")
  message(FATAL_ERROR "bed.csv header is '${header}'")
endif()
# Bad input: camera 3 loses frame 5 -> exit status 2 and a message naming it.
file(RENAME ${DIR}/cam3/00005.tif ${DIR}/gone.tif)
execute_process(
  COMMAND ${CHUTELAB} ptv --camera ${DIR}/cam1.yaml --camera ${DIR}/cam2.yaml
          --camera ${DIR}/cam3.yaml --frames ${DIR}/cam1/%05d.tif --frames ${DIR}/cam2/%05d.tif
          --frames ${DIR}/cam3/%05d.tif --out ${DIR}/bad.h5
  RESULT_VARIABLE rc ERROR_VARIABLE err)
if(NOT rc EQUAL 2 OR NOT err MATCHES "frame 5")
  message(FATAL_ERROR "missing frame: exit ${rc}, message '${err}'")
endif()
# Unknown key: exit 2.
execute_process(
  COMMAND ${CHUTELAB} bedheight --tracks ${DIR}/tracks.h5 --out ${DIR}/bed2.h5
          --set bedheight.z_cels=3
  RESULT_VARIABLE rc ERROR_VARIABLE err)
if(NOT rc EQUAL 2 OR NOT err MATCHES "z_cels")
  message(FATAL_ERROR "unknown key: exit ${rc}, message '${err}'")
endif()
file(REMOVE_RECURSE ${DIR})
