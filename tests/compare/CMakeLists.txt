chutelab_test(NAME compare_tests
  SOURCES compare_test.cpp report_render_test.cpp cli_test.cpp dem_run_test.cpp
  DEPS chutelab_compare chutelab_dem)
# The command-line contract runs the built executable when it is part of this build.
if(TARGET chutelab)
  target_compile_definitions(compare_tests PRIVATE CHUTELAB_EXE="$<TARGET_FILE:chutelab>")
  add_dependencies(compare_tests chutelab)
endif()
