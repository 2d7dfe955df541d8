# Peer cross-check and speed against LAMMPS on ../shared/dem_bench (see RESULTS.md).
add_executable(dem_peer_check peer_check.cpp)
target_link_libraries(dem_peer_check PRIVATE chutelab_dem)
chutelab_target_defaults(dem_peer_check)
