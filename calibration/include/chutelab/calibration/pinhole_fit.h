// Fitting a pinhole camera with distortion (pinhole.h) to calibration points with Ceres:
// a direct linear transform start (points on two or more planes, or a 3-D target), then a
// robust bundle over intrinsics, distortion and pose, then outlier rejection.
#pragma once

#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "chutelab/calibration/fit.h"
#include "chutelab/calibration/pinhole.h"

namespace chutelab::calibration {

// Which distortion terms are free (the others stay 0).
struct PinholeDistortion {
  bool k1 = true, k2 = true, k3 = false, p1 = true, p2 = true;
  int FreeCount() const { return k1 + k2 + k3 + p1 + p2; }
  std::string ToString() const;  // "k1k2p1p2", "none"
  // Parses "none" or a concatenation of k1, k2, k3, p1, p2; false if malformed.
  static bool FromString(const std::string& text, PinholeDistortion* distortion);
};

struct PinholeFitOptions {
  PinholeDistortion distortion;
  RobustOptions robust;
  // Warm start (cross-validation folds): begin at these parameters (the terms not free in
  // `distortion` are set to 0) with this inlier set (one flag per point, empty = all), and skip
  // the plain least-squares round that the linear start needs.
  std::optional<PinholeParameters> start;
  std::vector<bool> start_inlier;
  bool IsValid(std::string* why) const { return robust.IsValid(why); }
};

// Throws InputError if the points cannot determine the camera (fewer than 2 planes and no
// 3-D spread, too few dots, degenerate geometry).
std::unique_ptr<PinholeModel> FitPinhole(std::span<const CalibrationPoint> points,
                                         cv::Size image_size, const PinholeFitOptions& options,
                                         CalibrationSummary* summary = nullptr);

}  // namespace chutelab::calibration
