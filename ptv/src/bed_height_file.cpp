// The bed-height product's reader (its writer, WriteBedHeight, is in bed_height.cpp).
#include <cmath>

#include "chutelab/core/error.h"
#include "chutelab/core/product_checks.h"
#include "chutelab/ptv/bed_height.h"

namespace chutelab::ptv {

BedHeightMap ReadBedHeight(const H5File& file) {
  const std::string& path = file.path();
  RequireDatasets(file, {"z", "x", "height", "valid"});
  BedHeightMap map;
  map.z = ReadDoubles(file, "z");
  map.x = ReadDoubles(file, "x");
  if (map.z.empty() || map.x.empty()) throw InputError(path + ": empty bed-height product");
  CheckIncreasing(map.z, path, "z");
  CheckIncreasing(map.x, path, "x");
  CheckShape(file, "height", map.z.size(), map.x.size());
  CheckShape(file, "valid", map.z.size(), map.x.size());
  map.height = ReadDoubles(file, "height");
  map.valid = file.Read<std::uint8_t>("valid").data;
  // A NaN where the product says valid is a broken product, never a column to drop quietly.
  CheckFinite(map.height, &map.valid, path, "height");
  std::size_t n = 0;
  for (const std::uint8_t v : map.valid) n += v != 0;
  if (n == 0) throw InputError(path + ": empty bed-height product (no valid column)");
  if (file.Exists("y")) {
    map.y = ReadDoubles(file, "y");
    CheckFinite(map.y, nullptr, path, "y");
    CheckIncreasing(map.y, path, "y");
  }
  if (file.HasAttribute("/", "track_count")) map.tracks = file.GetIntAttribute("/", "track_count");
  return map;
}

}  // namespace chutelab::ptv
