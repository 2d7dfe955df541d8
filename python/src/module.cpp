// The extension module chutelab._chutelab; the package chutelab (python/chutelab) re-exports it.
#include <fmt/format.h>
#include <pybind11/pybind11.h>

#include <cstdint>
#include <string>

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

  // The library's errors as Python's, with the same one-line messages as the command, cut
  // where a message echoes a huge value (a 10 MB string given as an option).
  static py::exception<Cancelled> cancelled(m, "Cancelled", PyExc_RuntimeError);
  py::register_exception_translator([](std::exception_ptr error) {
    auto cut = [](const char* what) {
      const std::string text = what;
      return text.size() <= 2000
                 ? text
                 : text.substr(0, 1000) + fmt::format("... ({} characters)", text.size());
    };
    try {
      if (error) std::rethrow_exception(error);
    } catch (const InputError& e) {
      PyErr_SetString(PyExc_ValueError, cut(e.what()).c_str());
    } catch (const IoError& e) {
      PyErr_SetString(PyExc_OSError, cut(e.what()).c_str());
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

  // For the tests: where the engines see a 2-D image array's pixels (its own address: no copy).
  m.def("_image_address", [](const py::array& image) {
    return reinterpret_cast<std::uintptr_t>(python::ImageView(image, "image").data);
  });

  python::BindFrames(m);
  python::BindPiv(m);
  python::BindCalibration(m);
  python::BindPtv(m);
  python::BindDem(m);
  python::BindProducts(m);
}
