// Pieces shared by every model fit: residual statistics, Z levels, option checks, summaries.
#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "chutelab/calibration/fit.h"
#include "fit_internal.h"
#include "outliers.h"

namespace chutelab::calibration {

bool RobustOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& text) {
    if (why) *why = text;
    return false;
  };
  if (!(loss_scale_sigma > 0)) return fail("robust.loss_scale_sigma: must be > 0");
  if (!(outlier_sigma > 0)) return fail("robust.outlier_sigma: must be > 0");
  if (!(min_outlier_px >= 0)) return fail("robust.min_outlier_px: must be >= 0");
  if (max_rejection_rounds < 0) return fail("robust.max_rejection_rounds: must be >= 0");
  if (!(max_condition_number > 1)) return fail("robust.max_condition_number: must be > 1");
  return true;
}

bool SoloffFitOptions::IsValid(std::string* why) const {
  return orders.IsValid(why) && robust.IsValid(why);
}

std::string CalibrationSummary::BriefReport() const {
  return fmt::format(
      "{}: {} parameters, {} points ({} rejected), RMS {:.4f} px, max {:.4f} px, condition "
      "number {:.3g}, {} rejection rounds, {} solver iterations, {:.3f} s, {}",
      model, parameter_count, statistics.point_count, statistics.outlier_count, statistics.rms_px,
      statistics.max_px, statistics.condition_number, rejection_rounds, solver_iterations, time_s,
      termination);
}

namespace internal {

double LevelTolerance(std::span<const CalibrationPoint> points) {
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(1e300), hi = -lo;
  for (const auto& p : points) {
    lo = lo.cwiseMin(p.world);
    hi = hi.cwiseMax(p.world);
  }
  const double extent = points.empty() ? 0 : (hi - lo).norm();
  return std::max(1e-12, 1e-7 * extent);
}

int LevelIndex(const std::vector<double>& levels, double z, double tolerance) {
  for (std::size_t i = 0; i < levels.size(); ++i) {
    if (std::abs(levels[i] - z) <= tolerance) return static_cast<int>(i);
  }
  return -1;
}

double RobustSigma(std::vector<double> values) {
  if (values.empty()) return 0;
  auto middle = values.begin() + values.size() / 2;
  std::nth_element(values.begin(), middle, values.end());
  return 1.4826 * *middle;
}

void CheckPoints(std::span<const CalibrationPoint> points, const std::string& what) {
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (!points[i].pixel.allFinite() || !points[i].world.allFinite()) {
      throw InputError(fmt::format("{}: point {} is not finite", what, i + 1));
    }
  }
  // All dots on one line (in 3-D): the scatter of world positions has rank < 2.
  if (points.size() >= 2) {
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const auto& p : points) mean += p.world;
    mean /= static_cast<double>(points.size());
    Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
    for (const auto& p : points) scatter += (p.world - mean) * (p.world - mean).transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eigen(scatter);
    const Eigen::Vector3d values = eigen.eigenvalues().cwiseMax(0);
    if (values[1] <= 1e-14 * values[2]) {
      throw InputError(what +
                       ": all calibration points lie on one line; the model is undetermined");
    }
    // The plate directions: the dots' X-Y positions must not all lie on one line.
    const Eigen::Matrix2d xy = scatter.topLeftCorner<2, 2>();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eigen_xy(xy);
    const Eigen::Vector2d v = eigen_xy.eigenvalues().cwiseMax(0);
    if (v[0] <= 1e-14 * v[1]) {
      throw InputError(what +
                       ": the dots' X-Y positions all lie on one line; the model is undetermined");
    }
  }
}

}  // namespace internal

std::vector<double> DistinctLevels(std::span<const CalibrationPoint> points) {
  std::vector<double> z;
  for (const auto& p : points) z.push_back(p.world.z());
  std::sort(z.begin(), z.end());
  const double tolerance = internal::LevelTolerance(points);
  std::vector<double> levels;
  std::size_t start = 0;
  for (std::size_t i = 1; i <= z.size(); ++i) {
    if (i == z.size() || z[i] - z[i - 1] > tolerance) {
      double sum = 0;
      for (std::size_t j = start; j < i; ++j) sum += z[j];
      levels.push_back(sum / static_cast<double>(i - start));
      start = i;
    }
  }
  return levels;
}

FitStatistics ComputeStatistics(const CameraModel& model, std::span<const CalibrationPoint> points,
                                const std::vector<bool>* inlier) {
  FitStatistics s;
  const std::vector<double> levels = DistinctLevels(points);
  const double tolerance = internal::LevelTolerance(points);
  s.planes.resize(levels.size());
  for (std::size_t i = 0; i < levels.size(); ++i) s.planes[i].z_m = levels[i];
  double sum_sq = 0;
  std::vector<double> plane_sum_sq(levels.size(), 0);
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (inlier && !(*inlier)[i]) {
      ++s.outlier_count;
      continue;
    }
    const double r = (model.Project(points[i].world) - points[i].pixel).norm();
    const int level = std::max(0, internal::LevelIndex(levels, points[i].world.z(), tolerance));
    ++s.point_count;
    sum_sq += r * r;
    s.max_px = std::max(s.max_px, r);
    PlaneResiduals& plane = s.planes[level];
    ++plane.count;
    plane_sum_sq[level] += r * r;
    plane.max_px = std::max(plane.max_px, r);
  }
  s.rms_px = s.point_count ? std::sqrt(sum_sq / s.point_count) : 0;
  for (std::size_t i = 0; i < levels.size(); ++i) {
    s.planes[i].rms_px = s.planes[i].count ? std::sqrt(plane_sum_sq[i] / s.planes[i].count) : 0;
  }
  std::erase_if(s.planes, [](const PlaneResiduals& p) { return p.count == 0; });
  return s;
}

namespace internal {

double RejectOutliers(const std::vector<Eigen::Vector2d>& residuals, const RobustOptions& robust,
                      std::vector<bool>* inlier, CalibrationSummary* summary, bool* changed) {
  std::vector<double> components;
  for (std::size_t i = 0; i < residuals.size(); ++i) {
    if (!(*inlier)[i]) continue;
    components.push_back(std::abs(residuals[i].x()));
    components.push_back(std::abs(residuals[i].y()));
  }
  const double sigma = RobustSigma(components);
  const double threshold = std::max(robust.outlier_sigma * sigma, robust.min_outlier_px);
  summary->outlier_threshold_px = threshold;
  summary->outlier_sigma_px = sigma;
  *changed = false;
  for (std::size_t i = 0; i < residuals.size(); ++i) {
    const bool keep = residuals[i].norm() <= threshold;
    if (keep != (*inlier)[i]) *changed = true;
    (*inlier)[i] = keep;
  }
  return sigma;
}

void FinishFit(CameraModel* model, std::span<const CalibrationPoint> points, cv::Size image_size,
               const std::vector<bool>& inlier, double condition,
               std::chrono::steady_clock::time_point start, CalibrationSummary* local,
               CalibrationSummary* summary) {
  model->set_image_size(image_size);
  CalibratedVolume volume;
  volume.min = Eigen::Vector3d::Constant(1e300);
  volume.max = -volume.min;
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (!inlier[i]) continue;
    volume.min = volume.min.cwiseMin(points[i].world);
    volume.max = volume.max.cwiseMax(points[i].world);
  }
  model->set_volume(volume);
  FitStatistics statistics = ComputeStatistics(*model, points, &inlier);
  statistics.condition_number = condition;
  model->set_statistics(statistics);
  local->statistics = statistics;
  local->inlier = inlier;
  local->time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (summary) *summary = std::move(*local);
}

}  // namespace internal

}  // namespace chutelab::calibration
