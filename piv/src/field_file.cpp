#include "chutelab/piv/field_file.h"

#include "chutelab/core/error.h"
#include "chutelab/core/product_checks.h"

namespace chutelab::piv {

namespace {

void CheckUnits(const H5File& file, const char* name, const std::string& expected) {
  if (file.Exists(name) && file.HasAttribute(name, "units") &&
      file.GetStringAttribute(name, "units") != expected) {
    throw InputError(file.path() + ": unknown units '" + file.GetStringAttribute(name, "units") +
                     "' of dataset " + name + " (expected " + expected + ")");
  }
}

}  // namespace

FieldFile ReadField(const H5File& file) {
  const std::string& path = file.path();
  RequireDatasets(file, {"x", "y", "mean/u", "mean/v", "std/u", "std/v", "count"},
                  " (not a time-averaged PIV field)");
  for (const char* name : {"x", "y"}) CheckUnits(file, name, "px");
  for (const char* name : {"u", "v"}) CheckUnits(file, name, "px/pair");
  FieldFile f;
  f.x = ReadDoubles(file, "x");
  f.y = ReadDoubles(file, "y");
  if (f.x.empty() || f.y.empty()) throw InputError(path + ": empty PIV product (no nodes)");
  CheckFinite(f.x, nullptr, path, "x");
  CheckFinite(f.y, nullptr, path, "y");
  CheckIncreasing(f.x, path, "x");
  CheckIncreasing(f.y, path, "y");
  for (const char* name : {"mean/u", "mean/v", "std/u", "std/v", "count"}) {
    CheckShape(file, name, f.y.size(), f.x.size());
  }
  f.count = file.Read<std::int32_t>("count").data;
  std::vector<std::uint8_t> valid(f.count.size());
  std::size_t n_valid = 0;
  for (std::size_t k = 0; k < f.count.size(); ++k) n_valid += valid[k] = f.count[k] > 0;
  if (n_valid == 0) throw InputError(path + ": empty PIV product (no node with count > 0)");
  for (const auto& [name, data] : {std::pair{"mean/u", &f.mean_u},
                                   {"mean/v", &f.mean_v},
                                   {"std/u", &f.std_u},
                                   {"std/v", &f.std_v}}) {
    *data = ReadDoubles(file, name);
    CheckFinite(*data, &valid, path, name);
  }
  f.ensemble = file.HasAttribute("/", "ensemble") && file.GetIntAttribute("/", "ensemble");
  if (file.HasAttribute("/", "dt")) f.dt_s = file.GetDoubleAttribute("/", "dt");
  if (file.HasAttribute("/", "px_per_m")) f.px_per_m = file.GetDoubleAttribute("/", "px_per_m");
  if (file.HasAttribute("/", "rpm")) f.rpm = file.GetDoubleAttribute("/", "rpm");
  return f;
}

}  // namespace chutelab::piv
