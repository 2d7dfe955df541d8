# Every third-party dependency is found here, once, so modules only name imported targets.
find_package(PkgConfig REQUIRED)
# Debian ships no usable CMake config for FFTW: single precision through pkg-config.
pkg_check_modules(FFTW3F REQUIRED IMPORTED_TARGET fftw3f)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Ceres REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C CXX HL)
find_package(yaml-cpp REQUIRED)
find_package(CLI11 REQUIRED)
find_package(spdlog REQUIRED)
find_package(fmt REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(OpenSSL 3 REQUIRED COMPONENTS Crypto)
find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(Threads REQUIRED)
if(CHUTELAB_BUILD_TESTS)
  find_package(GTest REQUIRED)
endif()
if(CHUTELAB_BUILD_BENCH)
  find_package(benchmark REQUIRED)
endif()

# HDF5's CMake module gives variables, not targets: wrap them once.
add_library(chutelab_hdf5 INTERFACE)
target_include_directories(chutelab_hdf5 SYSTEM INTERFACE ${HDF5_INCLUDE_DIRS})
target_link_libraries(chutelab_hdf5 INTERFACE ${HDF5_CXX_LIBRARIES} ${HDF5_HL_LIBRARIES}
                                              ${HDF5_C_LIBRARIES})
target_compile_definitions(chutelab_hdf5 INTERFACE ${HDF5_DEFINITIONS})
