// What every binding shares: NumPy arrays as cv::Mat views, keyword arguments as a configuration
// section (read and checked by the same code as the command's YAML), progress that honours
// Ctrl-C, and result arrays that view C++ storage.
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <opencv2/core.hpp>

#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "chutelab/core/config.h"
#include "chutelab/core/progress.h"

namespace chutelab::python {

namespace py = pybind11;

// A 2-D uint8, uint16 or float32 array as a cv::Mat over the same memory (no copy; rows may
// have any stride, pixels must be adjacent). ValueError naming `name` otherwise. The Mat is
// valid while `array` is alive.
cv::Mat ImageView(const py::array& array, const std::string& name);

// `kwargs` as the YAML section `section` (nested dicts are maps, lists are sequences), read
// back through Config so that values, ranges and unknown keys are checked exactly as in a
// configuration file; messages name "keyword arguments".
Config ConfigFromKwargs(std::string_view section, const py::dict& kwargs);

// The options of `section` from keyword arguments: `read(node, &options)` is the command's reader
// of that section, and unknown keys are refused as in a file.
template <class Options, class Reader>
Options OptionsFromKwargs(std::string_view section, const py::dict& kwargs, Reader read) {
  const Config config = ConfigFromKwargs(section, kwargs);
  Options options;
  read(config.Root().Child(section), &options);
  config.CheckUnknownKeys();
  return options;
}

// A ProgressCallback that calls `callback(stage, done, total, detail)` under the GIL when it is
// not None (returning False stops the work), and stops the work on Ctrl-C: the call then raises
// KeyboardInterrupt (see module.cpp).
ProgressCallback PythonProgress(py::object callback);
// Set by PythonProgress when Ctrl-C stopped the work; read and cleared by the translator of
// chutelab::Cancelled.
bool TakeInterrupted();

// A NumPy array of `shape` over `data`, kept alive by `owner` (no copy).
template <class T>
py::array_t<T> ViewOf(const std::vector<T>& data, std::vector<py::ssize_t> shape,
                      py::handle owner) {
  return py::array_t<T>(std::move(shape), data.data(), owner);
}

// A NumPy array that owns `data` (moved, no copy of the elements).
template <class T>
py::array_t<T> ArrayOf(std::vector<T>&& data, std::vector<py::ssize_t> shape) {
  auto* owned = new std::vector<T>(std::move(data));
  py::capsule free(owned, [](void* p) { delete static_cast<std::vector<T>*>(p); });
  return py::array_t<T>(std::move(shape), owned->data(), free);
}

// Runs `work` with the GIL released (long calls; the library's threads run meanwhile).
template <class Work>
auto WithoutGil(Work&& work) {
  py::gil_scoped_release release;
  return work();
}

}  // namespace chutelab::python
