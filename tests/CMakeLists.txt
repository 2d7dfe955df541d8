find_package(GTest REQUIRED)
find_package(OpenCV 4 REQUIRED COMPONENTS imgcodecs)  # input tests write images
find_package(yaml-cpp REQUIRED)
foreach(module core piv calibration ptv dem synth compare e2e)
  if((module IN_LIST CHUTELAB_BUILT_MODULES OR module STREQUAL "e2e") AND
     EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()

# Fuzz targets need every module they read with.
set(fuzz_modules core piv calibration ptv dem compare)
set(fuzz_missing ${fuzz_modules})
list(REMOVE_ITEM fuzz_missing ${CHUTELAB_BUILT_MODULES})
if(NOT fuzz_missing)
  add_subdirectory(fuzz)
  add_subdirectory(input)
endif()
