# Speed and accuracy measurements of the PIV engine (figures recorded in RESULTS.md).
add_executable(piv_error_table piv_error_table.cpp)
target_link_libraries(piv_error_table PRIVATE chutelab_piv chutelab_synth)
chutelab_target_defaults(piv_error_table)

add_executable(piv_speed piv_speed.cpp)
target_link_libraries(piv_speed PRIVATE chutelab_piv chutelab_synth PkgConfig::FFTW3F
                                        benchmark::benchmark)
target_compile_definitions(piv_speed PRIVATE CHUTELAB_SHARED_DIR="${PROJECT_SOURCE_DIR}/../shared")
chutelab_target_defaults(piv_speed)

add_executable(piv_error_budget piv_error_budget.cpp)
target_link_libraries(piv_error_budget PRIVATE chutelab_piv chutelab_synth)
chutelab_target_defaults(piv_error_budget)

add_executable(piv_side_by_side piv_side_by_side.cpp)
target_link_libraries(piv_side_by_side PRIVATE chutelab_piv chutelab_synth)
chutelab_target_defaults(piv_side_by_side)
