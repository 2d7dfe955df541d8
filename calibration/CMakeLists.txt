# Camera calibration: camera models (Soloff polynomial, pinhole with distortion), their fits,
# dot detection and plate-grid matching, lines of sight and triangulation.
find_package(Ceres REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
chutelab_module(NAME calibration
  SOURCES src/calibrate.cpp src/camera_io.cpp src/camera_model.cpp src/dots.cpp src/fit_common.cpp
          src/fit_pinhole.cpp src/fit_soloff.cpp src/grid.cpp src/pinhole.cpp src/pipeline.cpp
          src/soloff.cpp src/target.cpp
  DEPS chutelab_core Ceres::ceres Eigen3::Eigen)
