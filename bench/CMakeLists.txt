find_package(benchmark REQUIRED)
find_package(OpenMP REQUIRED COMPONENTS CXX)  # ptv_bench times its own threads
foreach(module piv calibration ptv dem synth)
  if((module IN_LIST CHUTELAB_BUILT_MODULES OR module STREQUAL "e2e") AND
     EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()
