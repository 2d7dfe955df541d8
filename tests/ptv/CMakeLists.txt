chutelab_test(NAME ptv_tests
  SOURCES detection_test.cpp tracking_test.cpp bed_height_test.cpp correspondence_test.cpp
          pipeline_test.cpp myptv_frame_test.cpp defaults_test.cpp beads_test.cpp
  DEPS chutelab_ptv chutelab_synth chutelab_calibration)

# The command-line contract of the issue, run on a small synthetic sample.
add_executable(write_ptv_sample write_ptv_sample.cpp)
target_link_libraries(write_ptv_sample PRIVATE chutelab_ptv chutelab_synth chutelab_calibration)
chutelab_target_defaults(write_ptv_sample)
if(TARGET chutelab)
  add_test(NAME ptv_cli_contract
           COMMAND ${CMAKE_COMMAND} -DWRITER=$<TARGET_FILE:write_ptv_sample>
                   -DCHUTELAB=$<TARGET_FILE:chutelab> -DDIR=${CMAKE_CURRENT_BINARY_DIR}/cli_sample
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/run_ptv_cli.cmake)
endif()
