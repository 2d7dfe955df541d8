// One round of outlier rejection, shared by the model fits (not part of the API).
#pragma once

#include <Eigen/Dense>

#include <vector>

#include "chutelab/calibration/fit.h"

namespace chutelab::calibration::internal {

// sigma = the robust (1.4826 MAD) scale of the inliers' residual components; a point is an
// inlier when its residual norm is within max(outlier_sigma sigma, min_outlier_px). Updates
// *inlier and the threshold and sigma in *summary; returns sigma, and *changed when a point
// changed side.
double RejectOutliers(const std::vector<Eigen::Vector2d>& residuals, const RobustOptions& robust,
                      std::vector<bool>* inlier, CalibrationSummary* summary, bool* changed);

}  // namespace chutelab::calibration::internal
