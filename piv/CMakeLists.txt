# Debian ships no usable CMake config for FFTW: single precision through pkg-config.
find_package(PkgConfig REQUIRED)
pkg_check_modules(FFTW3F REQUIRED IMPORTED_TARGET GLOBAL fftw3f)  # GLOBAL: bench/piv times FFTW alone
find_package(OpenMP REQUIRED COMPONENTS CXX)
chutelab_module(NAME piv
  SOURCES src/correlation.cpp src/interpolation.cpp src/validation.cpp src/piv.cpp
          src/average.cpp src/field_file.cpp src/io.cpp src/options.cpp src/sequence.cpp
  DEPS chutelab_core PkgConfig::FFTW3F OpenMP::OpenMP_CXX)
