chutelab_test(NAME dem_tests
  SOURCES dump_import_test.cpp physics_test.cpp scene_test.cpp
  DEPS chutelab_dem)

# The command-line contract: a short run succeeds, an unknown key is refused with its name.
if(TARGET chutelab)
  add_test(NAME dem_cli_small_scene
           COMMAND chutelab dem --config ${PROJECT_SOURCE_DIR}/data_samples/scenes/small.yaml
                   --out ${CMAKE_CURRENT_BINARY_DIR}/cli_small.h5 --set dem.run.end_time=0.02
                   --set dem.run.average_time=0.01)
  add_test(NAME dem_cli_unknown_key
           COMMAND chutelab dem --config ${PROJECT_SOURCE_DIR}/data_samples/scenes/small.yaml
                   --out ${CMAKE_CURRENT_BINARY_DIR}/cli_bad.h5 --set dem.rpmm=16)
  set_tests_properties(dem_cli_unknown_key PROPERTIES
                       PASS_REGULAR_EXPRESSION "unknown key 'dem.rpmm'")
  # LIGGGHTS beside chutelab on the small scene cut at 0.1 m, its dump read back (dem import).
  add_test(NAME dem_liggghts_small_scene
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/liggghts_small_test.sh $<TARGET_FILE:chutelab>
                   ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/liggghts_small)
  set_tests_properties(dem_liggghts_small_scene PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
endif()

# Two MPI ranks against one process (ranks_test.cpp), when the DEM is built with MPI.
if(CHUTELAB_HAVE_MPI)
  find_package(OpenMP REQUIRED COMPONENTS CXX)
  add_executable(dem_ranks_tests ranks_test.cpp)
  target_link_libraries(dem_ranks_tests PRIVATE chutelab_dem OpenMP::OpenMP_CXX GTest::gtest)
  target_include_directories(dem_ranks_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
  target_compile_definitions(dem_ranks_tests PRIVATE
    CHUTELAB_SHARED_DIR="${PROJECT_SOURCE_DIR}/../shared")
  chutelab_target_defaults(dem_ranks_tests)
  add_test(NAME dem_ranks
           COMMAND ${MPIEXEC_EXECUTABLE} ${MPIEXEC_NUMPROC_FLAG} 2 --oversubscribe
                   $<TARGET_FILE:dem_ranks_tests>)
  if(TARGET chutelab)
    add_test(NAME dem_ranks_cli
             COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/ranks_cli_test.sh $<TARGET_FILE:chutelab>
                     ${MPIEXEC_EXECUTABLE} ${PROJECT_SOURCE_DIR}/data_samples/scenes/small.yaml
                     ${CMAKE_CURRENT_BINARY_DIR}/ranks_cli)
    set(ranks_tests dem_ranks dem_ranks_cli)
  else()
    set(ranks_tests dem_ranks)
  endif()
  # OpenMPI refuses root without the first two (CI runs as root). Under ASan, LeakSanitizer
  # would report what OpenMPI keeps until exit (in libmpi and in components whose frames it
  # cannot name, so no suppression matches); the engine's code is leak-checked by dem_tests,
  # and ASan's other checks stay on here.
  set_tests_properties(${ranks_tests} PROPERTIES TIMEOUT 900 PROCESSORS 2 ENVIRONMENT
    "OMPI_ALLOW_RUN_AS_ROOT=1;OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1;ASAN_OPTIONS=detect_leaks=0")
endif()
