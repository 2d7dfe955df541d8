# Synthetic data with exact answers. Several generators (particle images, dot plates, tracer
# sequences, DEM renderings) live side by side, a .cpp each; synth renders DEM runs, so it reads
# them through dem's reader.
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
chutelab_module(NAME synth
  SOURCES src/camera.cpp src/dem_recording.cpp src/dem_render.cpp src/dot_plate.cpp
          src/particle_images.cpp src/piv_geometry.cpp src/recordings.cpp src/rig.cpp
          src/scene_renderer.cpp src/tracers.cpp
  DEPS chutelab_core chutelab_dem Eigen3::Eigen)
