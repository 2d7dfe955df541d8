// Helpers shared by the model fits (not part of the API).
#pragma once

#include <Eigen/Dense>
#include <opencv2/core.hpp>

#include <chrono>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "chutelab/calibration/pinhole_fit.h"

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
// Pinhole options while matching dots to a target: distortion as flexible as `matched` dots
// allow (none below radial_from, k1 from radial_from, k1 k2 p1 p2 from full_from).
PinholeFitOptions MatchingPinholeOptions(std::size_t matched, std::size_t radial_from,
                                         std::size_t full_from);
// The end of every fit: image size, calibrated volume (the inliers' bounding box), statistics
// over the inliers into the model and `local`, the fit's wall time since `start`; `local` is
// then moved to *summary when given.
void FinishFit(CameraModel* model, std::span<const CalibrationPoint> points, cv::Size image_size,
               const std::vector<bool>& inlier, double condition,
               std::chrono::steady_clock::time_point start, CalibrationSummary* local,
               CalibrationSummary* summary);

}  // namespace chutelab::calibration::internal
