find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenMP REQUIRED COMPONENTS CXX)
chutelab_module(NAME dem
  SOURCES src/contact.cpp src/engine.cpp src/engine_checkpoint.cpp src/engine_contacts.cpp
          src/engine_forces.cpp src/engine_integrate.cpp src/engine_neighbours.cpp
          src/dump_import.cpp src/engine_ranks.cpp src/field_average.cpp src/ranks.cpp src/run.cpp src/run_file.cpp src/scene.cpp
  DEPS chutelab_core OpenMP::OpenMP_CXX Eigen3::Eigen)
# No fused multiply-add contraction: the AVX2 clones of the kernels would otherwise fuse where
# the optimiser happens to see a*b+c, which differs between Release and sanitizer builds; the
# chaotic flow then diverges. With it off, every build gives the same bits. No trapping math:
# GCC may then compute both sides of a select, so that the kernels with `done ? v : v + h`
# vectorise (it changes no value: only whether FP exceptions could be raised).
target_compile_options(chutelab_dem PRIVATE -ffp-contract=off -fno-trapping-math)
# MPI ranks (`mpirun -np N chutelab dem`) when an MPI library is installed (Debian:
# libopenmpi-dev); without it the engine runs in one process, as before.
option(CHUTELAB_MPI "Spread the DEM over MPI ranks when MPI is found" ON)
if(CHUTELAB_MPI)
  find_package(MPI COMPONENTS CXX)
endif()
if(MPI_CXX_FOUND)
  target_link_libraries(chutelab_dem PRIVATE MPI::MPI_CXX)
  target_compile_definitions(chutelab_dem PRIVATE CHUTELAB_HAVE_MPI)
  set(CHUTELAB_HAVE_MPI ON CACHE INTERNAL "the DEM is built with MPI")
else()
  set(CHUTELAB_HAVE_MPI OFF CACHE INTERNAL "the DEM is built with MPI")
endif()
