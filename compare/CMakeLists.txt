# Experiment-vs-simulation comparison: reading the products, alignment, sampling at stations,
# metrics, and the self-contained HTML report (figures drawn by compare/scripts/report_figures.py
# with Debian's matplotlib).
find_package(nlohmann_json 3 REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(OpenSSL 3 REQUIRED COMPONENTS Crypto)
chutelab_module(NAME compare
  SOURCES src/inputs.cpp src/products.cpp src/compare.cpp src/report.cpp src/digest.cpp
  DEPS chutelab_core chutelab_piv chutelab_ptv chutelab_dem chutelab_synth
       nlohmann_json::nlohmann_json
  PRIVATE_DEPS yaml-cpp OpenSSL::Crypto)
# The figure script is found next to the executable (../share/chutelab), where it is installed,
# or in the source tree; a copy in the build tree keeps build/apps/chutelab self-sufficient.
target_compile_definitions(chutelab_compare PRIVATE
  CHUTELAB_COMPARE_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}")
configure_file(scripts/report_figures.py ${PROJECT_BINARY_DIR}/share/chutelab/report_figures.py
               COPYONLY)
install(PROGRAMS scripts/report_figures.py DESTINATION share/chutelab)
