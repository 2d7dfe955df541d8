# The bad-input probes of issue 16 on the built executable.
if(TARGET chutelab)
  chutelab_test(NAME input_cli_tests SOURCES input_cli_test.cpp
                DEPS chutelab_compare chutelab_hdf5 opencv_imgcodecs yaml-cpp)
  target_compile_definitions(input_cli_tests PRIVATE CHUTELAB_EXE="$<TARGET_FILE:chutelab>")
  add_dependencies(input_cli_tests chutelab)
endif()
