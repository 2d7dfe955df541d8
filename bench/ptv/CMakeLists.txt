# Speed and accuracy-vs-setting runs for 3D-PTV (figures in RESULTS.md; not part of ctest).
add_executable(ptv_bench ptv_bench.cpp)
target_include_directories(ptv_bench PRIVATE ${PROJECT_SOURCE_DIR}/tests/ptv)
target_link_libraries(ptv_bench PRIVATE chutelab_ptv chutelab_synth chutelab_calibration
                                        OpenMP::OpenMP_CXX)
chutelab_target_defaults(ptv_bench)

# Issue 14's full 30-frame defaults measurement (the suite runs a 12-frame cut).
add_executable(ptv_issue_bench ptv_issue_bench.cpp)
target_include_directories(ptv_issue_bench PRIVATE ${PROJECT_SOURCE_DIR}/tests/ptv)
target_link_libraries(ptv_issue_bench PRIVATE chutelab_ptv chutelab_synth chutelab_calibration)
chutelab_target_defaults(ptv_issue_bench)

# Coloured tracer beads (issue 29): three 1-MP RGB cameras, ~300 tracers, speed and 3-D error.
add_executable(bead_bench bead_bench.cpp)
target_include_directories(bead_bench PRIVATE ${PROJECT_SOURCE_DIR}/tests/ptv)
target_link_libraries(bead_bench PRIVATE chutelab_ptv chutelab_synth chutelab_calibration
                                         OpenMP::OpenMP_CXX)
chutelab_target_defaults(bead_bench)
