chutelab_test(NAME piv_tests
  SOURCES correlation_test.cpp accuracy_test.cpp hard_cases_test.cpp io_test.cpp
          real_pairs_test.cpp sequence_test.cpp synth_test.cpp
  DEPS chutelab_piv chutelab_synth opencv_imgcodecs)  # tests write images with OpenCV

# The command-line contract: chutelab piv A B --out field.h5 --csv field.csv on a real pair.
find_program(PIV_SYSTEM_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(TARGET chutelab)
  add_test(NAME piv_cli_contract
           COMMAND ${CMAKE_COMMAND} -DCHUTELAB=$<TARGET_FILE:chutelab>
                   -DPYTHON=${PIV_SYSTEM_PYTHON3} -DCHECK=${CMAKE_CURRENT_SOURCE_DIR}/check_piv_h5.py
                   -DSHARED=${PROJECT_SOURCE_DIR}/../shared -DOUT=${CMAKE_CURRENT_BINARY_DIR}/cli
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/run_cli_contract.cmake)
  # The script prints this line and returns when the reference pair is missing outside CI.
  set_tests_properties(piv_cli_contract PROPERTIES SKIP_REGULAR_EXPRESSION "skipped: no ")
  # --sequence of one real recording (../shared/camera_files/beam.mraw, 4 frames): two pairs.
  add_test(NAME piv_cli_container_sequence
           COMMAND chutelab piv --sequence ${PROJECT_SOURCE_DIR}/../shared/camera_files/beam.mraw
                   --out ${CMAKE_CURRENT_BINARY_DIR}/cli_beam_mraw.h5 --threads 1)
  set_tests_properties(piv_cli_container_sequence PROPERTIES PASS_REGULAR_EXPRESSION
                       "pass 2: 64x5 windows")
  # The recording states 50 000 fps: dt is taken from it, and a dt_s that disagrees is refused.
  add_test(NAME piv_cli_container_dt
           COMMAND chutelab piv --sequence ${PROJECT_SOURCE_DIR}/../shared/camera_files/beam.mraw
                   --out ${CMAKE_CURRENT_BINARY_DIR}/cli_beam_dt.h5 --threads 1)
  set_tests_properties(piv_cli_container_dt PROPERTIES PASS_REGULAR_EXPRESSION
                       "dt_s = 2e-05 s from the frame rate of .*beam.mraw \\(50000 fps\\)")
  add_test(NAME piv_cli_container_dt_disagrees
           COMMAND chutelab piv --sequence ${PROJECT_SOURCE_DIR}/../shared/camera_files/beam.mraw
                   --out ${CMAKE_CURRENT_BINARY_DIR}/cli_beam_dt2.h5 --threads 1
                   --set piv.dt_s=0.001)
  set_tests_properties(piv_cli_container_dt_disagrees PROPERTIES PASS_REGULAR_EXPRESSION
                       "piv.dt_s = 0.001 s disagrees with the frame rate of")
endif()
