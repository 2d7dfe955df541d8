cmake_minimum_required(VERSION 3.25)
project(chutelab VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(CHUTELAB_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(CHUTELAB_BUILD_TESTS "Build the test suite" ON)
option(CHUTELAB_BUILD_BENCH "Build the benchmarks" ON)
# Off for users (a newer compiler's first new warning must not break their build); CI sets it.
option(CHUTELAB_WERROR "Treat warnings as errors in chutelab code" OFF)

option(CHUTELAB_FUZZ "Build the fuzz targets for libFuzzer (clang; see bench/fuzz/run)" OFF)

if(CHUTELAB_FUZZ)
  add_compile_options(-fsanitize=fuzzer-no-link)
  # clang 14 cannot multiversion function templates (piv, dem): the fuzz build goes without.
  # (A function-like -D is dropped from COMPILE_DEFINITIONS, so it goes in as an option.)
  add_compile_options("-Dtarget_clones(...)=unused")
endif()
if(CHUTELAB_SANITIZE)
  # g++'s "undefined" leaves out float-cast-overflow (a huge double cast to int), which clang's
  # fuzz build found twice in product readers.
  add_compile_options(-fsanitize=address,undefined,float-cast-overflow -fno-omit-frame-pointer
                      -fno-sanitize-recover=undefined,float-cast-overflow)
  add_link_options(-fsanitize=address,undefined,float-cast-overflow)
endif()

include(cmake/ChutelabTarget.cmake)

# Modules in data-flow order; each folder holds one library. CHUTELAB_MODULES selects a subset
# (e.g. "core;piv") for a quicker build of one part; what the chosen modules link comes with them.
set(CHUTELAB_MODULES "core;piv;calibration;ptv;dem;synth;compare" CACHE STRING "Modules to build")
set(chutelab_all_modules core piv calibration ptv dem synth compare)
# Modules each one links besides core (keep in step with its CMakeLists).
set(chutelab_needs_ptv calibration)
set(chutelab_needs_synth dem)
set(chutelab_needs_compare piv ptv dem synth)
# The tests and benchmarks make their cases with synth.
set(chutelab_wanted core ${CHUTELAB_MODULES})
if(CHUTELAB_BUILD_TESTS OR CHUTELAB_BUILD_BENCH)
  list(APPEND chutelab_wanted synth)
endif()
set(chutelab_reverse ${chutelab_all_modules})
list(REVERSE chutelab_reverse)
foreach(module ${chutelab_reverse})  # users before what they use: one pass closes the set
  if(module IN_LIST chutelab_wanted)
    list(APPEND chutelab_wanted ${chutelab_needs_${module}})
  endif()
endforeach()
foreach(module ${CHUTELAB_MODULES})
  if(NOT module IN_LIST chutelab_all_modules)
    message(FATAL_ERROR "CHUTELAB_MODULES: no module '${module}' (modules: ${chutelab_all_modules})")
  endif()
endforeach()
# The Python module (python/) links the libraries into a shared object, so they are built
# position-independent when it is on; looked for before the modules are added.
include(cmake/ChutelabPython.cmake)
set(CHUTELAB_BUILT_MODULES "")
foreach(module ${chutelab_all_modules})
  if(module IN_LIST chutelab_wanted)
    list(APPEND CHUTELAB_BUILT_MODULES ${module})
    add_subdirectory(${module})
  endif()
endforeach()
message(STATUS "chutelab modules: ${CHUTELAB_BUILT_MODULES}")
add_subdirectory(apps)

if(CHUTELAB_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(CHUTELAB_PYTHON_FOUND)
  add_subdirectory(python)
endif()
if(CHUTELAB_BUILD_BENCH)
  add_subdirectory(bench)
endif()
