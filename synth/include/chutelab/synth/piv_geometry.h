// geometry.yaml of `chutelab render dem` (docs/formats.md): where the PIV frames lie in the chute
// frame. Its one writer and one reader; `compare` reads it to align a PIV field.
#pragma once

#include <array>
#include <optional>
#include <string>
#include <vector>

namespace chutelab::synth {

struct PivGeometry {
  double px_per_m = 0;  // 0 = not stated
  double dt_s = 0;      // between the images of a pair; 0 = not stated
  double surface_y_m = 0;
  std::array<int, 2> image_size{0, 0};
  // chute_from_image (key alias image_to_chute): chute (z, x) in m of image (x_px, y_px, 1).
  std::array<double, 3> z_from_px{0, 0, 0}, x_from_px{0, 0, 0};
  double affine_rms_m = 0;
  std::vector<double> snapshot_times_s;
  double rpm = -1;  // < 0 = not stated
  // The straight-line pair model against the DEM's tracer paths (px), when measured.
  std::optional<std::array<double, 2>> path_rms_max_px;
};

void WritePivGeometry(const PivGeometry& geometry, const std::string& path);
// InputError naming the file and the key for anything missing or not a finite number.
PivGeometry ReadPivGeometry(const std::string& path);

}  // namespace chutelab::synth
