# Calibration speed: one camera from four 2-MP plate images; triangulation throughput.
add_executable(calibration_bench calibration_bench.cpp)
target_link_libraries(calibration_bench PRIVATE chutelab_calibration chutelab_synth
                                                benchmark::benchmark)
chutelab_target_defaults(calibration_bench)
