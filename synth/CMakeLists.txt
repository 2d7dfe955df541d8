# Synthetic data with exact answers. Several generators (particle images, dot plates, tracer
# sequences, DEM renderings) live side by side; each is a .cpp in src/.
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
file(GLOB synth_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
if(synth_sources)
  # synth renders DEM runs, so it reads them through dem's reader.
  chutelab_module(NAME synth SOURCES ${synth_sources} DEPS chutelab_core chutelab_dem Eigen3::Eigen)
endif()
