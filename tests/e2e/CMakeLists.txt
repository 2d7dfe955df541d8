# The README's main job on the bundled samples, with its comparison against the truth checked.
find_program(SYSTEM_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(SYSTEM_PYTHON3 AND TARGET chutelab_piv AND TARGET chutelab_ptv AND TARGET chutelab_dem)
  add_test(NAME e2e_sample_chain
           COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/run_chain $<TARGET_FILE:chutelab>
                   ${PROJECT_SOURCE_DIR}/data_samples ${CMAKE_CURRENT_BINARY_DIR}/chain --check)
  set_tests_properties(e2e_sample_chain PROPERTIES TIMEOUT 600)
endif()
