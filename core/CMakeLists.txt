find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc)
# Images are read and written with libpng and libtiff directly, not OpenCV's imgcodecs: Debian's
# imgcodecs links GDAL, whose ~100 libraries add over 100 ms to every command's start-up.
find_package(PNG REQUIRED)
find_package(TIFF 4.5 REQUIRED)
find_package(JPEG REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(HDF5 REQUIRED COMPONENTS C CXX HL)
find_package(yaml-cpp REQUIRED)
find_package(fmt REQUIRED)
find_package(spdlog REQUIRED)
find_package(OpenMP REQUIRED COMPONENTS CXX)

# HDF5's CMake module gives variables, not targets: wrapped once, for core's pimpl (hdf5.cpp)
# and the few tests that open files with the C API.
add_library(chutelab_hdf5 INTERFACE)
target_include_directories(chutelab_hdf5 SYSTEM INTERFACE ${HDF5_INCLUDE_DIRS})
target_link_libraries(chutelab_hdf5 INTERFACE ${HDF5_CXX_LIBRARIES} ${HDF5_HL_LIBRARIES}
                                              ${HDF5_C_LIBRARIES})
target_compile_definitions(chutelab_hdf5 INTERFACE ${HDF5_DEFINITIONS})
chutelab_module(NAME core
  SOURCES src/error.cpp src/camera_files.cpp src/columns.cpp src/config.cpp src/image.cpp src/image_sequence.cpp
          src/hdf5.cpp src/limits.cpp src/output.cpp src/product_checks.cpp src/progress.cpp
          src/runtime.cpp src/text_table.cpp
  DEPS opencv_core opencv_imgproc yaml-cpp fmt::fmt spdlog::spdlog
       OpenMP::OpenMP_CXX Eigen3::Eigen
  PRIVATE_DEPS chutelab_hdf5 PNG::PNG TIFF::TIFF JPEG::JPEG)
target_compile_definitions(chutelab_core PRIVATE CHUTELAB_VERSION="${PROJECT_VERSION}")
