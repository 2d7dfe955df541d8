foreach(module core piv calibration ptv dem synth compare e2e)
  if((module IN_LIST CHUTELAB_MODULES OR module STREQUAL "e2e") AND
     EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()
