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

# Each product's layout stands only in its owner's sources (docs/architecture.md).
find_program(ARCHITECTURE_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
add_test(NAME architecture_product_owners
         COMMAND ${ARCHITECTURE_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/architecture/check_owners.py
                 ${PROJECT_SOURCE_DIR})
# The bundled samples are what their manifest lists (data_samples/manifest rewrites it).
add_test(NAME data_samples_manifest COMMAND bash ${PROJECT_SOURCE_DIR}/data_samples/manifest --check)
