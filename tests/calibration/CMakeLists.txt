chutelab_test(NAME calibration_tests
  SOURCES camera_model_test.cpp dots_test.cpp grid_perspective_test.cpp myptv_test.cpp
          pipeline_test.cpp target_test.cpp
  DEPS chutelab_calibration chutelab_synth opencv_imgcodecs)  # reads the report figure
