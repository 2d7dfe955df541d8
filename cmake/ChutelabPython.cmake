# Decides whether the Python module is built: CHUTELAB_PYTHON (on by default) and Python 3 with
# its headers, NumPy and pybind11 found. Sets CHUTELAB_PYTHON_FOUND and, when found,
# CMAKE_POSITION_INDEPENDENT_CODE for every library. Sanitizer and fuzz builds go without: a
# Python interpreter cannot load an ASan-instrumented extension unless libasan is preloaded.
option(CHUTELAB_PYTHON "Build the Python module (needs python3-dev, python3-numpy, pybind11-dev)" ON)
set(CHUTELAB_PYTHON_FOUND OFF)
if(CHUTELAB_PYTHON AND NOT CHUTELAB_SANITIZE AND NOT CHUTELAB_FUZZ)
  # Debian's python3-numpy, python3-pybind11 and python3-xarray belong to the system Python; a
  # pyenv or venv interpreter earlier on PATH would have none of them.
  if(NOT Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
    set(Python3_EXECUTABLE /usr/bin/python3)
  endif()
  find_package(Python3 COMPONENTS Interpreter Development.Module NumPy)
  if(Python3_FOUND AND Python3_NumPy_FOUND)
    find_package(pybind11 2.10 CONFIG QUIET)
  endif()
  set(chutelab_python_modules piv calibration ptv dem)
  set(chutelab_python_modules_built ON)
  foreach(module ${chutelab_python_modules})
    if(NOT module IN_LIST chutelab_wanted)
      set(chutelab_python_modules_built OFF)
    endif()
  endforeach()
  if(Python3_FOUND AND Python3_NumPy_FOUND AND pybind11_FOUND AND chutelab_python_modules_built)
    set(CHUTELAB_PYTHON_FOUND ON)
    set(CMAKE_POSITION_INDEPENDENT_CODE ON)
    message(STATUS "chutelab: Python module on (${Python3_EXECUTABLE}, pybind11 ${pybind11_VERSION})")
  elseif(NOT chutelab_python_modules_built)
    message(STATUS "chutelab: Python module off (needs the modules ${chutelab_python_modules})")
  elseif(DEFINED ENV{CI})
    message(FATAL_ERROR "chutelab: CI wants the Python module: install python3-dev, python3-numpy "
                        "and pybind11-dev (scripts/install-deps), or set -DCHUTELAB_PYTHON=OFF")
  else()
    message(STATUS "chutelab: Python module off (needs python3-dev, python3-numpy, pybind11-dev)")
  endif()
endif()
