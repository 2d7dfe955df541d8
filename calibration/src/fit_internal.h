// Helpers shared by the model fits (not part of the API).
#pragma once

#include <Eigen/Dense>

#include <memory>
#include <span>
#include <string>
#include <vector>

#include "chutelab/calibration/fit.h"
#include "chutelab/core/error.h"

namespace chutelab::calibration::internal {

// Two world Z values closer than this are the same plate level (metres).
double LevelTolerance(std::span<const CalibrationPoint> points);
// Index of the level within `tolerance` of z, or -1.
int LevelIndex(const std::vector<double>& levels, double z, double tolerance);
// 1.4826 * median(values): the standard deviation of Gaussian data, robust to outliers.
double RobustSigma(std::vector<double> values);
// Throws InputError for non-finite points or points all on one line.
void CheckPoints(std::span<const CalibrationPoint> points, const std::string& what);
// Affine camera pixel = A [X Y Z 1] (A [X Y 1] if the points are coplanar), least squares: the
// start of target matching from a few hand-picked points.
std::unique_ptr<CameraModel> FitAffine(std::span<const CalibrationPoint> points);

}  // namespace chutelab::calibration::internal
