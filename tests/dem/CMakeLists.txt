chutelab_test(NAME dem_tests
  SOURCES physics_test.cpp scene_test.cpp
  DEPS chutelab_dem)

# The command-line contract: a short run succeeds, an unknown key is refused with its name.
if(TARGET chutelab)
  add_test(NAME dem_cli_small_scene
           COMMAND chutelab dem --config ${PROJECT_SOURCE_DIR}/data_samples/scenes/small.yaml
                   --out ${CMAKE_CURRENT_BINARY_DIR}/cli_small.h5 --set dem.run.end_time=0.02
                   --set dem.run.average_time=0.01)
  add_test(NAME dem_cli_unknown_key
           COMMAND chutelab dem --config ${PROJECT_SOURCE_DIR}/data_samples/scenes/small.yaml
                   --out ${CMAKE_CURRENT_BINARY_DIR}/cli_bad.h5 --set dem.rpmm=16)
  set_tests_properties(dem_cli_unknown_key PROPERTIES
                       PASS_REGULAR_EXPRESSION "unknown key 'dem.rpmm'")
endif()
