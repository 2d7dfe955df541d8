file(GLOB calibration_test_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
chutelab_test(NAME calibration_tests
  SOURCES ${calibration_test_sources}
  DEPS chutelab_calibration chutelab_synth opencv_imgcodecs)  # reads the report figure
