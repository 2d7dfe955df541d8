// The extension module chutelab._chutelab; the package chutelab (python/chutelab) re-exports it.
#include <pybind11/pybind11.h>

#include "bindings.h"
#include "chutelab/core/error.h"
#include "chutelab/core/runtime.h"
#include "chutelab/core/version.h"
#include "convert.h"

namespace py = pybind11;

PYBIND11_MODULE(_chutelab, m) {
  using namespace chutelab;
  m.doc() = "chutelab: PIV, camera calibration, 3D-PTV and DEM for granular chute flows";
  m.attr("__version__") = Version();

  // The library's errors as Python's, with the same one-line messages as the command.
  static py::exception<Cancelled> cancelled(m, "Cancelled", PyExc_RuntimeError);
  py::register_exception_translator([](std::exception_ptr error) {
    try {
      if (error) std::rethrow_exception(error);
    } catch (const InputError& e) {
      PyErr_SetString(PyExc_ValueError, e.what());
    } catch (const IoError& e) {
      PyErr_SetString(PyExc_OSError, e.what());
    } catch (const Cancelled& e) {
      if (python::TakeInterrupted()) {
        PyErr_SetNone(PyExc_KeyboardInterrupt);
      } else {
        cancelled(e.what());
      }
    } catch (const InternalError& e) {
      PyErr_SetString(PyExc_RuntimeError, e.what());
    }
  });

  InitLogging(LogLevel::kQuiet);  // a library in a notebook: warnings and errors only
  m.def("set_threads", &SetThreadCount, py::arg("threads"),
        "Threads for every parallel stage (0 = all cores, the default).");
  m.def("threads", &ThreadCount, "The thread count in use.");

  python::BindPiv(m);
  python::BindProducts(m);
}
