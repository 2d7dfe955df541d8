// PIV products: the HDF5 field of DESIGN.md, the CSV export and OpenPIV's text format.
#pragma once

#include <string>
#include <vector>

#include "chutelab/core/config.h"
#include "chutelab/core/hdf5.h"
#include "chutelab/piv/average.h"
#include "chutelab/piv/piv.h"

namespace chutelab::piv {

// Scales from image units to SI; both zero (or either) = px per pair.
struct Units {
  double px_per_m = 0.0;
  double dt_s = 0.0;
  bool Metric() const { return px_per_m > 0.0 && dt_s > 0.0; }
  // (m/s) per (px/pair).
  double VelocityScale() const { return Metric() ? 1.0 / (px_per_m * dt_s) : 1.0; }
};

// What one run produced: one field per pair (or a single ensemble field) and the time average.
struct PivProduct {
  std::vector<PivField> pairs;
  std::vector<std::string> pair_names;  // "a.png b.png" per pair
  std::string dt_source;  // where units.dt_s came from (the setting, a recording's frame rate)
  FieldAverage average;
  bool ensemble = false;
  Units units;
};

// The DESIGN.md layout: x, y (px, dimension scales), pair, u, v, flag, peak_ratio
// [pair, y, x]; mean/u, mean/v, std/u, std/v, count [y, x]; root attributes dt, px_per_m (0 = not
// given) and the provenance. With both units, velocity/u, velocity/v and mean/velocity_u,
// mean/velocity_v in m/s as well.
void WritePivH5(const std::string& path, const PivProduct& product, const Provenance& provenance);

// `x,y,u,v,flag` (one header line), image coordinates; u, v in px per pair, or m/s with units.
void WriteFieldCsv(const std::string& path, const PivField& field, const Units& units);
// The mean: flag 0 where count > 0, else 2.
void WriteAverageCsv(const std::string& path, const PivField& grid, const FieldAverage& average,
                     const Units& units);

enum class OpenPivCoordinates { kImage, kRightHanded };
inline constexpr EnumNames<OpenPivCoordinates, 2> kOpenPivCoordinateNames{
    {{"image", OpenPivCoordinates::kImage}, {"right_handed", OpenPivCoordinates::kRightHanded}}};

// OpenPIV's text format: `# x y u v flags mask` tab separated. flags: 0 valid, 1 replaced or
// invalid; mask: 1 masked (our kInvalid), else 0. kRightHanded: y' = (height - 1) - y, v' = -v
// (openpiv-python's own convention); kImage: as stored.
void WriteOpenPivText(const std::string& path, const PivField& field, int image_height,
                      OpenPivCoordinates coordinates, const Units& units);

}  // namespace chutelab::piv
