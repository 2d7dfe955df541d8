# Camera calibration: camera models (Soloff polynomial, pinhole with distortion), their fits,
# dot detection and plate-grid matching, lines of sight and triangulation.
find_package(Ceres REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
file(GLOB calibration_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
chutelab_module(NAME calibration
  SOURCES ${calibration_sources}
  DEPS chutelab_core Ceres::ceres Eigen3::Eigen)
