// Reading the PIV field product (docs/formats.md, kind `piv_field`; written by WritePivH5 in
// io.h): the time average other modules use, checked.
//
//   const H5File file = H5File::OpenReadOnly("field.h5");
//   const FieldFile field = ReadField(file);  // InputError naming the file and the dataset
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "chutelab/core/hdf5.h"

namespace chutelab::piv {

struct FieldFile {
  std::vector<double> x, y;  // window centres, px (strictly increasing)
  // The time average [y][x], px per pair; finite where count > 0.
  std::vector<double> mean_u, mean_v, std_u, std_v;
  std::vector<std::int32_t> count;  // valid samples per node
  bool ensemble = false;            // ensemble correlation: std is not a sample spread
  double dt_s = 0, px_per_m = 0;    // 0 = not given
  std::optional<double> rpm;        // the table rate, when the product states it
};

// Requires x, y, mean/u, mean/v, std/u, std/v, count and at least one node with count > 0.
FieldFile ReadField(const H5File& file);

}  // namespace chutelab::piv
