// Fitting camera models to calibration points (pixel <-> world correspondences).
//
//   SoloffFitOptions options;                 // 3-3-2, Huber loss, 5-sigma outlier rejection
//   CalibrationSummary summary;
//   auto model = FitSoloff(points, image_size, options, &summary);   // InputError if the data
//   std::string text = summary.BriefReport();                        // cannot fix the model
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <memory>
#include <span>
#include <string>
#include <vector>

#include "chutelab/calibration/camera_model.h"
#include "chutelab/calibration/pinhole.h"
#include "chutelab/calibration/soloff.h"
#include "chutelab/core/config.h"

namespace chutelab::calibration {

struct CalibrationPoint {
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();  // px
  Eigen::Vector3d world = Eigen::Vector3d::Zero();  // metres
};

enum class RobustLoss { kNone, kHuber, kCauchy };
inline constexpr EnumNames<RobustLoss, 3> kRobustLossNames{
    {{"none", RobustLoss::kNone}, {"huber", RobustLoss::kHuber}, {"cauchy", RobustLoss::kCauchy}}};

// Shared by every model fit: the robust refinement and the outlier rejection.
struct RobustOptions {
  RobustLoss loss = RobustLoss::kHuber;
  // Loss scale = loss_scale_sigma * robust sigma (1.4826 MAD) of the linear start's residuals.
  double loss_scale_sigma = 1.345;
  // A point whose residual exceeds max(outlier_sigma * sigma, min_outlier_px) is rejected.
  double outlier_sigma = 5.0;
  double min_outlier_px = 0.3;
  int max_rejection_rounds = 4;
  // Fits whose normalised design (or Jacobian) has a larger condition number are refused.
  double max_condition_number = 1e9;
  bool IsValid(std::string* why) const;
};

struct SoloffFitOptions {
  SoloffOrders orders;
  RobustOptions robust;
  // Warm start (cross-validation folds): the inlier set to begin the rejection rounds with, one
  // flag per point (empty = all points). A good start usually settles in one round.
  std::vector<bool> start_inlier;
  bool IsValid(std::string* why) const;
};

// What a fit did.
struct CalibrationSummary {
  std::string model;  // "soloff 3-3-2", "pinhole k1k2p1p2"
  int parameter_count = 0;
  int rejection_rounds = 0;
  int solver_iterations = 0;  // Ceres iterations, all rounds
  double time_s = 0;
  std::string termination;   // why the last Ceres solve stopped
  FitStatistics statistics;  // over the inliers (outlier_count says how many were dropped)
  std::vector<bool> inlier;  // one per input point
  // The rejection rule of the last round: residual > outlier_threshold_px = max(outlier_sigma *
  // outlier_sigma_px, min_outlier_px), sigma the robust (1.4826 MAD) residual scale.
  double outlier_threshold_px = 0;
  double outlier_sigma_px = 0;
  std::string BriefReport() const;
};

// Residual statistics of `model` over `points` (only those with inlier[i], if given), grouped
// by world Z.
FitStatistics ComputeStatistics(const CameraModel& model, std::span<const CalibrationPoint> points,
                                const std::vector<bool>* inlier = nullptr);

// Distinct world Z levels of the points (tolerance relative to the volume size), ascending.
std::vector<double> DistinctLevels(std::span<const CalibrationPoint> points);

// Soloff polynomial: normalised coordinates, linear least squares start, Ceres refinement with
// the robust loss, outlier rejection. Throws InputError (naming the problem: too few dots, too
// few planes for the Z order, dots on one line, ill-conditioned) if the data cannot determine
// the model.
std::unique_ptr<SoloffModel> FitSoloff(std::span<const CalibrationPoint> points,
                                       cv::Size image_size, const SoloffFitOptions& options,
                                       CalibrationSummary* summary = nullptr);

}  // namespace chutelab::calibration
