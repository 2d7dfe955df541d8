// chutelab._read_h5 and chutelab._check_camera: what chutelab.read and chutelab.open
// (python/chutelab/products.py) stand on. The HDF5 reader knows no product layout: it returns
// every group and dataset as core's H5File sees it (type, shape, dimension scales, attributes),
// so each format keeps its one owner (docs/architecture.md) and any product reads faithfully.
#include <pybind11/stl.h>

#include <fmt/format.h>

#include <algorithm>
#include <string>
#include <utility>
#include <variant>
#include <vector>

#include "bindings.h"
#include "chutelab/calibration/camera_model.h"
#include "chutelab/core/error.h"
#include "chutelab/core/hdf5.h"
#include "convert.h"

namespace chutelab::python {

namespace {

py::dict Attributes(const H5Object& object) {
  py::dict attributes;
  for (const auto& attribute : object.attributes) {
    attributes[py::str(attribute.first)] =
        std::visit([](const auto& v) { return py::cast(v); }, attribute.second);
  }
  return attributes;
}

template <class T>
py::array ReadArray(const H5File& file, const std::string& name) {
  NdArray<T> array = file.Read<T>(name);
  std::vector<py::ssize_t> shape(array.shape.begin(), array.shape.end());
  return ArrayOf(std::move(array.data), std::move(shape));
}

// The dataset in its own element type (no conversion).
py::array ReadDataset(const H5File& file, const H5Object& object) {
  const std::string& t = object.type;
  if (t == "float32") return ReadArray<float>(file, object.path);
  if (t == "float64") return ReadArray<double>(file, object.path);
  if (t == "int32") return ReadArray<std::int32_t>(file, object.path);
  if (t == "int64") return ReadArray<std::int64_t>(file, object.path);
  if (t == "uint8") return ReadArray<std::uint8_t>(file, object.path);
  if (t == "uint16") return ReadArray<std::uint16_t>(file, object.path);
  if (t == "uint32") return ReadArray<std::uint32_t>(file, object.path);
  if (t == "uint64") return ReadArray<std::uint64_t>(file, object.path);
  throw InputError(fmt::format("{}: dataset '{}' holds {} values, which chutelab.read cannot read",
                               file.path(), object.path, t));
}

bool Under(const std::string& path, const std::string& group) {
  return group.empty() || path == group ||
         (path.size() > group.size() && path.compare(0, group.size(), group) == 0 &&
          path[group.size()] == '/');
}

// {"groups": {path: attributes}, "datasets": {path: {"data", "scales", "is_scale", "attrs"}}}:
// every group's attributes, and the datasets under `group` ("" = all) with the dimension scales
// they use.
py::dict ReadH5(const std::string& path, std::string group) {
  while (!group.empty() && group.front() == '/') group.erase(0, 1);
  while (!group.empty() && group.back() == '/') group.pop_back();
  const H5File file = H5File::OpenReadOnly(path);
  const std::vector<H5Object> objects = file.Objects();
  if (!group.empty() && !file.Exists(group)) {
    throw InputError(fmt::format("{}: no group or dataset '{}'", path, group));
  }
  std::vector<std::string> wanted;
  for (const H5Object& object : objects) {
    if (!object.is_dataset || !Under(object.path, group)) continue;
    wanted.push_back(object.path);
    for (const std::string& scale : object.scales) {
      if (!scale.empty()) wanted.push_back(scale);
    }
  }
  py::dict groups, datasets;
  for (const H5Object& object : objects) {
    if (!object.is_dataset) {
      groups[py::str(object.path)] = Attributes(object);
      continue;
    }
    if (std::find(wanted.begin(), wanted.end(), object.path) == wanted.end()) continue;
    py::dict entry;
    entry["data"] = ReadDataset(file, object);
    entry["scales"] = object.scales;
    entry["is_scale"] = object.is_scale;
    entry["attrs"] = Attributes(object);
    datasets[py::str(object.path)] = entry;
  }
  py::dict result;
  result["groups"] = groups;
  result["datasets"] = datasets;
  return result;
}

}  // namespace

void BindProducts(py::module_& m) {
  m.def("_read_h5", &ReadH5, py::arg("path"), py::arg("group") = "",
        "Every group's attributes and every dataset under `group` of an HDF5 file, as core's "
        "H5File reads them (chutelab.read builds on this).");
  m.def(
      "_check_camera", [](const std::string& path) { (void)calibration::LoadCameraModel(path); },
      py::arg("path"),
      "Reads a camera file with the calibration module's reader: ValueError naming the file "
      "and key if it is not a valid camera model.");
}

}  // namespace chutelab::python
