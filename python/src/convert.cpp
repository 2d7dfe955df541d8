#include "convert.h"

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <atomic>
#include <cmath>

#include "chutelab/core/error.h"

namespace chutelab::python {

namespace {

std::atomic<bool> interrupted{false};

// A value echoed in a message: its first 60 characters and how many more there were.
std::string Cut(const std::string& text) {
  if (text.size() <= 80) return text;
  return fmt::format("{}... ({} characters)", text.substr(0, 60), text.size());
}

// Python values as YAML: strings quoted (so "true" stays a string), floats in the shortest
// text that reads back to the same double.
void Emit(YAML::Emitter& out, py::handle value, const std::string& path) {
  if (value.is_none()) {
    out << YAML::Null;
  } else if (py::isinstance<py::bool_>(value)) {
    out << value.cast<bool>();
  } else if (py::isinstance<py::int_>(value)) {
    // Python's ints have no bound; an option's do (the key's range check says which).
    int overflow = 0;
    const long long n = PyLong_AsLongLongAndOverflow(value.ptr(), &overflow);
    if (overflow != 0) {
      throw InputError(fmt::format("keyword arguments: {}: {} is out of any option's range", path,
                                   Cut(py::str(value).cast<std::string>())));
    }
    out << n;
  } else if (py::isinstance<py::float_>(value)) {
    const double x = value.cast<double>();
    // YAML's spellings, so a NaN reaches the option's own range check (and its message).
    out << (std::isnan(x)   ? std::string(".nan")
            : std::isinf(x) ? std::string(x > 0 ? ".inf" : "-.inf")
                            : fmt::format("{}", x));
  } else if (py::isinstance<py::str>(value)) {
    out << YAML::DoubleQuoted << value.cast<std::string>();
  } else if (py::isinstance<py::dict>(value)) {
    out << YAML::BeginMap;
    for (const auto& [key, item] : value.cast<py::dict>()) {
      const std::string name = py::str(key);
      out << YAML::Key << name << YAML::Value;
      Emit(out, item, path + "." + name);
    }
    out << YAML::EndMap;
  } else if (py::isinstance<py::list>(value) || py::isinstance<py::tuple>(value) ||
             py::isinstance<py::array>(value)) {
    out << YAML::Flow << YAML::BeginSeq;
    for (const auto& item : value) Emit(out, item, path);
    out << YAML::EndSeq;
  } else if (py::hasattr(value, "__float__")) {  // NumPy scalars
    Emit(out, py::float_(py::reinterpret_borrow<py::object>(value)), path);
  } else {
    throw InputError(fmt::format("keyword arguments: {}: cannot use a {} as an option value", path,
                                 py::str(value.get_type().attr("__name__")).cast<std::string>()));
  }
}

}  // namespace

cv::Mat ImageView(const py::array& array, const std::string& name) {
  if (array.ndim() != 2) {
    throw InputError(
        fmt::format("{}: a 2-D array is needed, this one has {} dimensions", name, array.ndim()));
  }
  if (array.shape(0) == 0 || array.shape(1) == 0) {
    throw InputError(
        fmt::format("{}: empty image ({} x {} pixels)", name, array.shape(0), array.shape(1)));
  }
  int type = -1;
  if (array.dtype().is(py::dtype::of<std::uint8_t>())) type = CV_8UC1;
  if (array.dtype().is(py::dtype::of<std::uint16_t>())) type = CV_16UC1;
  if (array.dtype().is(py::dtype::of<float>())) type = CV_32FC1;
  if (type < 0) {
    throw InputError(fmt::format("{}: dtype {} is not supported (uint8, uint16 or float32)", name,
                                 py::str(array.dtype()).cast<std::string>()));
  }
  if (array.strides(1) != array.itemsize() ||
      array.strides(0) < array.shape(1) * array.itemsize()) {
    throw InputError(fmt::format(
        "{}: pixels of a row must be adjacent in memory (pass numpy.ascontiguousarray(...))",
        name));
  }
  return cv::Mat(static_cast<int>(array.shape(0)), static_cast<int>(array.shape(1)), type,
                 const_cast<void*>(array.data()), static_cast<std::size_t>(array.strides(0)));
}

Config ConfigFromKwargs(std::string_view section, const py::dict& kwargs) {
  YAML::Emitter out;
  out << YAML::BeginMap << YAML::Key << std::string(section) << YAML::Value;
  Emit(out, kwargs, std::string(section));
  out << YAML::EndMap;
  return Config::FromString(out.c_str(), "keyword arguments");
}

ProgressCallback PythonProgress(py::object callback) {
  // The library copies callbacks on its own threads: those copies share one reference, which is
  // dropped under the GIL.
  const std::shared_ptr<py::object> held(new py::object(std::move(callback)), [](py::object* p) {
    py::gil_scoped_acquire gil;
    delete p;
  });
  return [held](const ProgressEvent& event) {
    const py::object& user = *held;
    py::gil_scoped_acquire gil;
    if (PyErr_CheckSignals() != 0) {  // only the main thread sees signals; others get 0
      PyErr_Clear();
      interrupted = true;
      return false;
    }
    if (user.is_none()) return true;
    const py::object keep_going =
        user(std::string(event.stage), event.done, event.total, std::string(event.detail));
    return keep_going.is_none() || keep_going.cast<bool>();
  };
}

bool TakeInterrupted() { return interrupted.exchange(false); }

}  // namespace chutelab::python
