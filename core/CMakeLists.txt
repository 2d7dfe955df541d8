chutelab_module(NAME core
  SOURCES src/error.cpp src/columns.cpp src/config.cpp src/image.cpp src/hdf5.cpp src/limits.cpp
          src/output.cpp src/product_checks.cpp src/progress.cpp src/runtime.cpp
          src/text_table.cpp
  DEPS opencv_core opencv_imgproc opencv_imgcodecs yaml-cpp fmt::fmt spdlog::spdlog
       OpenMP::OpenMP_CXX Eigen3::Eigen
  PRIVATE_DEPS chutelab_hdf5)
target_link_libraries(chutelab_core PUBLIC chutelab_hdf5)
target_compile_definitions(chutelab_core PRIVATE CHUTELAB_VERSION="${PROJECT_VERSION}")
