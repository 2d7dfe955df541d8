foreach(module core piv calibration ptv dem synth compare e2e)
  if((module IN_LIST CHUTELAB_MODULES OR module STREQUAL "e2e") AND
     EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()

# Fuzz targets need every module they read with.
set(fuzz_modules core piv calibration ptv dem compare)
set(fuzz_missing ${fuzz_modules})
list(REMOVE_ITEM fuzz_missing ${CHUTELAB_MODULES})
if(NOT fuzz_missing)
  add_subdirectory(fuzz)
  add_subdirectory(input)
endif()
