chutelab_module(NAME dem
  SOURCES src/contact.cpp src/engine.cpp src/scene.cpp src/run.cpp src/run_file.cpp
  DEPS chutelab_core OpenMP::OpenMP_CXX Eigen3::Eigen)
