// Helpers shared by the model fits (not part of the API).
#pragma once

#include <Eigen/Dense>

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

}  // namespace chutelab::calibration::internal
