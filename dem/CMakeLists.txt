chutelab_module(NAME dem
  SOURCES src/contact.cpp src/engine.cpp src/engine_checkpoint.cpp src/engine_contacts.cpp
          src/engine_forces.cpp src/engine_integrate.cpp src/engine_neighbours.cpp src/scene.cpp
          src/run.cpp
  DEPS chutelab_core OpenMP::OpenMP_CXX Eigen3::Eigen)
