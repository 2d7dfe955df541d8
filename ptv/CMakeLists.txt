# 3D-PTV: 2-D detection, three-camera correspondence, tracking, track-density bed height.
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenMP REQUIRED COMPONENTS CXX)
chutelab_module(NAME ptv
  SOURCES src/detection.cpp src/tracking.cpp src/bed_height.cpp src/bed_height_file.cpp
          src/correspondence.cpp src/beads.cpp
          src/tracks_io.cpp src/pipeline.cpp src/settings.cpp
  DEPS chutelab_core chutelab_calibration Eigen3::Eigen ${OpenCV_LIBS}
  PRIVATE_DEPS OpenMP::OpenMP_CXX)
