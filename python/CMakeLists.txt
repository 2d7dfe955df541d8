# The Python module `chutelab` (pybind11 over the libraries; docs/python.md). Built into
# <build>/python/chutelab, importable with PYTHONPATH=<build>/python, and installed by
# `cmake --install` into the system Python's path (CHUTELAB_PYTHON_INSTALL_DIR).
pybind11_add_module(_chutelab MODULE
  src/module.cpp src/convert.cpp src/bind_frames.cpp src/bind_piv.cpp src/bind_calibration.cpp src/bind_ptv.cpp
  src/bind_dem.cpp src/bind_products.cpp)
target_link_libraries(_chutelab PRIVATE chutelab_piv chutelab_calibration chutelab_ptv
                                        chutelab_dem Python3::NumPy)
chutelab_target_defaults(_chutelab)
set(package_dir ${CMAKE_CURRENT_BINARY_DIR}/chutelab)
set_target_properties(_chutelab PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${package_dir})
set(python_sources chutelab/__init__.py chutelab/products.py)
foreach(source ${python_sources})
  configure_file(${source} ${CMAKE_CURRENT_BINARY_DIR}/${source} COPYONLY)
endforeach()

# Debian's layout: /usr/local/lib/python3.11/dist-packages is on the system Python's path.
set(CHUTELAB_PYTHON_INSTALL_DIR
    "lib/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/dist-packages"
    CACHE STRING "Where cmake --install puts the chutelab package (relative to the prefix)")
install(TARGETS _chutelab LIBRARY DESTINATION ${CHUTELAB_PYTHON_INSTALL_DIR}/chutelab)
install(FILES ${python_sources} DESTINATION ${CHUTELAB_PYTHON_INSTALL_DIR}/chutelab)

# One ctest per test file (pytest), so ctest -j runs them side by side.
if(CHUTELAB_BUILD_TESTS)
  set(python_tests frames piv calibration ptv dem products)
  foreach(name ${python_tests})
    add_test(NAME python_${name}
             COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider
                     ${CMAKE_CURRENT_SOURCE_DIR}/tests/test_${name}.py)
    set_tests_properties(python_${name} PROPERTIES TIMEOUT 600 ENVIRONMENT
      "PYTHONPATH=${CMAKE_CURRENT_BINARY_DIR};CHUTELAB_EXE=$<TARGET_FILE:chutelab>;CHUTELAB_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
  endforeach()
  # `cmake --install` gives an importable package (into a scratch prefix here).
  set(install_check ${CMAKE_CURRENT_BINARY_DIR}/install_check)
  add_test(NAME python_install
           COMMAND sh -c "rm -rf '${install_check}' && '${CMAKE_COMMAND}' --install '${CMAKE_BINARY_DIR}' --prefix '${install_check}' >/dev/null && cd / && PYTHONPATH='${install_check}/${CHUTELAB_PYTHON_INSTALL_DIR}' '${Python3_EXECUTABLE}' -c 'import chutelab, sys; assert chutelab.__file__.startswith(sys.argv[1]), chutelab.__file__; chutelab.Camera; chutelab.open' '${install_check}'")
  # The example of docs/python.md runs the lab's chain on data_samples and writes its figure.
  add_test(NAME python_example
           COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/examples/lab_chain.py
                   ${PROJECT_SOURCE_DIR}/data_samples ${CMAKE_CURRENT_BINARY_DIR}/lab_chain.png)
  set_tests_properties(python_example PROPERTIES TIMEOUT 600 ENVIRONMENT
    "PYTHONPATH=${CMAKE_CURRENT_BINARY_DIR}")
endif()
