#include "chutelab/core/product_checks.h"

#include <fmt/format.h>

#include <cmath>

#include "chutelab/core/error.h"

namespace chutelab {

namespace {

template <class T>
std::vector<double> ReadAsDouble(const H5File& file, const std::string& name) {
  const NdArray<T> a = file.Read<T>(name);
  return std::vector<double>(a.data.begin(), a.data.end());
}

}  // namespace

std::vector<double> ReadDoubles(const H5File& file, const std::string& name) {
  try {
    return ReadAsDouble<double>(file, name);
  } catch (const InputError&) {
    return ReadAsDouble<float>(file, name);
  }
}

void RequireDatasets(const H5File& file, const std::vector<std::string>& names,
                     const std::string& why) {
  for (const std::string& name : names) {
    if (!file.Exists(name)) throw InputError(file.path() + ": dataset " + name + " missing" + why);
  }
}

void CheckIncreasing(const std::vector<double>& a, const std::string& path,
                     const std::string& name) {
  for (std::size_t k = 1; k < a.size(); ++k) {
    if (!(a[k] > a[k - 1])) {
      throw InputError(path + ": dataset " + name + " is not strictly increasing");
    }
  }
}

void CheckFinite(const std::vector<double>& values, const std::vector<std::uint8_t>* valid,
                 const std::string& path, const std::string& name) {
  for (std::size_t k = 0; k < values.size(); ++k) {
    if ((valid == nullptr || (*valid)[k]) && !std::isfinite(values[k])) {
      throw InputError(fmt::format("{}: dataset {} holds {} at element {}{}", path, name, values[k],
                                   k, valid ? " (a valid node)" : ""));
    }
  }
}

void CheckShape(const H5File& file, const std::string& name, std::size_t rows, std::size_t cols) {
  const auto shape = file.Shape(name);
  if (shape.size() != 2 || shape[0] != rows || shape[1] != cols) {
    throw InputError(fmt::format("{}: dataset {} has shape {}, expected [{}, {}]", file.path(),
                                 name, fmt::join(shape, " x "), rows, cols));
  }
}

std::string ProductKind(const H5File& file) {
  return file.HasAttribute("/", "kind") ? file.GetStringAttribute("/", "kind") : "";
}

}  // namespace chutelab
