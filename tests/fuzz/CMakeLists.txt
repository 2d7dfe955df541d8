# Fuzz targets, each a libFuzzer LLVMFuzzerTestOneInput. In the normal build each links a small
# driver (fuzz_driver.cpp) and ctest runs it over a seed corpus and simple mutations of it (a
# smoke of seconds); bench/fuzz/run builds them with clang and CHUTELAB_FUZZ=ON
# (-fsanitize=fuzzer,address,undefined) and runs each for 10^5 inputs.
set(samples ${PROJECT_SOURCE_DIR}/data_samples)
set(seeds ${CMAKE_CURRENT_SOURCE_DIR}/seeds)

function(chutelab_fuzz_target name)
  cmake_parse_arguments(ARG "" "" "DEPS;SEEDS" ${ARGN})
  set(target fuzz_${name})
  if(CHUTELAB_FUZZ)
    add_executable(${target} ${name}_fuzz.cpp)
    target_link_options(${target} PRIVATE -fsanitize=fuzzer)
  else()
    add_executable(${target} ${name}_fuzz.cpp fuzz_driver.cpp)
    add_test(NAME fuzz_smoke_${name} COMMAND ${target} ${ARG_SEEDS})
    set_tests_properties(fuzz_smoke_${name} PROPERTIES TIMEOUT 300)
  endif()
  target_link_libraries(${target} PRIVATE ${ARG_DEPS})
  chutelab_target_defaults(${target})
endfunction()

chutelab_fuzz_target(image DEPS chutelab_core
  SEEDS ${seeds}/image ${samples}/piv/frame_00000.png ${samples}/ptv/cam1/00000.png)
chutelab_fuzz_target(config
  DEPS chutelab_piv chutelab_ptv chutelab_dem chutelab_calibration chutelab_compare
  SEEDS ${seeds}/config ${samples}/configs ${samples}/scenes ${samples}/ptv/sequence.yaml
        ${PROJECT_SOURCE_DIR}/compare/examples/validation_samples.yaml)
chutelab_fuzz_target(camera DEPS chutelab_calibration SEEDS ${seeds}/camera)
chutelab_fuzz_target(products DEPS chutelab_compare chutelab_ptv chutelab_hdf5
  SEEDS ${seeds}/products)
# The camera containers, one target each (seeds: small files from the writers of
# tests/core/camera_files_test.cpp).
chutelab_fuzz_target(cine DEPS chutelab_core SEEDS ${seeds}/cine)
chutelab_fuzz_target(mraw DEPS chutelab_core SEEDS ${seeds}/mraw)
chutelab_fuzz_target(tiff_stack DEPS chutelab_core SEEDS ${seeds}/tiff_stack)
