# Bed height from plate-frame tracks in the chute frame (bedheight.chute_from_world), and
# render dem's plate at a station (render_dem.ptv.plate_z_m).
if(TARGET chutelab_ptv AND TARGET chutelab_synth AND TARGET chutelab_dem)
  chutelab_test(NAME e2e_frames_tests SOURCES bed_height_frames_test.cpp
                DEPS chutelab_ptv chutelab_synth chutelab_dem)
  # The paper's kind of PTV recording: every bead rendered from dem.run.view, tracers found.
  chutelab_test(NAME e2e_bead_recording_tests SOURCES bead_recording_test.cpp
                DEPS chutelab_ptv chutelab_synth chutelab_dem)
  target_include_directories(e2e_bead_recording_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests/ptv)
endif()
# The DEM's tracer rate (dem.run.tracer_interval) that `chutelab render dem` renders PTV from.
if(TARGET chutelab_dem)
  chutelab_test(NAME e2e_dem_tracer_rate_tests SOURCES dem_tracer_rate_test.cpp DEPS chutelab_dem)
endif()
# The README's main job on the bundled samples (a DEM run rendered by `chutelab render dem`):
# every measurement checked against the DEM truth (scripts/demo_summary.py --check), the
# validation report's verdict must pass, and a doubled-friction DEM must fail it.
find_program(SYSTEM_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(SYSTEM_PYTHON3 AND TARGET chutelab_piv AND TARGET chutelab_ptv AND TARGET chutelab_dem AND
   TARGET chutelab_compare)
  add_test(NAME e2e_sample_chain
           COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/run_chain $<TARGET_FILE:chutelab>
                   ${PROJECT_SOURCE_DIR}/data_samples ${CMAKE_CURRENT_BINARY_DIR}/chain --check)
  # Release: measured 29 s wall on an idle 2-core machine (two DEM runs of 7 s each); the issue
  # asks < 3 min. Sanitized builds run several times slower.
  # Run alone: beside the threaded DEM tests on 2 cores it took over 180 s (35 s alone).
  set_tests_properties(e2e_sample_chain PROPERTIES RUN_SERIAL TRUE)
  if(CHUTELAB_SANITIZE)
    set_tests_properties(e2e_sample_chain PROPERTIES TIMEOUT 1200)
  else()
    set_tests_properties(e2e_sample_chain PROPERTIES TIMEOUT 180)
  endif()
endif()
# Outputs under faults (issue 16): one writer per output, refused runs touch nothing, restarts
# check the scene, SIGTERM and SIGKILL at random moments. Runs the `chutelab` command.
if(TARGET chutelab AND TARGET write_ptv_sample AND TARGET chutelab_dem AND TARGET chutelab_piv)
  chutelab_test(NAME e2e_outputs_tests SOURCES outputs_test.cpp DEPS chutelab_core)
  target_compile_definitions(e2e_outputs_tests PRIVATE CHUTELAB_EXE="$<TARGET_FILE:chutelab>"
                             PTV_SAMPLE_WRITER="$<TARGET_FILE:write_ptv_sample>")
  add_dependencies(e2e_outputs_tests chutelab write_ptv_sample)
endif()
