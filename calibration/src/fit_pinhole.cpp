// Pinhole-with-distortion fit: normalised direct linear transform (Hartley & Zisserman 2003,
// alg. 7.1) for the start, RQ decomposition into intrinsics and pose, then a Ceres solve over
// intrinsics, free distortion terms and pose with a robust loss, then outlier rejection.
#include <ceres/ceres.h>
#include <ceres/rotation.h>
#include <fmt/format.h>

#include <chrono>
#include <cmath>

#include "chutelab/calibration/pinhole_fit.h"
#include "fit_internal.h"
#include "outliers.h"

namespace chutelab::calibration {

std::string PinholeDistortion::ToString() const {
  std::string text;
  if (k1) text += "k1";
  if (k2) text += "k2";
  if (k3) text += "k3";
  if (p1) text += "p1";
  if (p2) text += "p2";
  return text.empty() ? "none" : text;
}

bool PinholeDistortion::FromString(const std::string& text, PinholeDistortion* distortion) {
  PinholeDistortion d{false, false, false, false, false};
  if (text != "none") {
    if (text.empty() || text.size() % 2 != 0) return false;
    for (std::size_t i = 0; i < text.size(); i += 2) {
      const std::string term = text.substr(i, 2);
      if (term == "k1")
        d.k1 = true;
      else if (term == "k2")
        d.k2 = true;
      else if (term == "k3")
        d.k3 = true;
      else if (term == "p1")
        d.p1 = true;
      else if (term == "p2")
        d.p2 = true;
      else
        return false;
    }
  }
  *distortion = d;
  return true;
}

namespace {

struct PinholeResidual {
  PinholeResidual(const Eigen::Vector2d& pixel, const Eigen::Vector3d& world)
      : pixel_(pixel), world_(world) {}
  template <class T>
  bool operator()(const T* intrinsics, const T* distortion, const T* rotation, const T* translation,
                  T* residual) const {
    const T w[3] = {T(world_.x()), T(world_.y()), T(world_.z())};
    T c[3];
    ceres::AngleAxisRotatePoint(rotation, w, c);
    for (int i = 0; i < 3; ++i) c[i] += translation[i];
    const T a = c[0] / c[2], b = c[1] / c[2];
    const T r2 = a * a + b * b;
    const T radial = T(1) + r2 * (distortion[0] + r2 * (distortion[1] + r2 * distortion[2]));
    const T ad = a * radial + T(2) * distortion[3] * a * b + distortion[4] * (r2 + T(2) * a * a);
    const T bd = b * radial + distortion[3] * (r2 + T(2) * b * b) + T(2) * distortion[4] * a * b;
    residual[0] = intrinsics[0] * ad + intrinsics[2] - T(pixel_.x());
    residual[1] = intrinsics[1] * bd + intrinsics[3] - T(pixel_.y());
    return true;
  }
  Eigen::Vector2d pixel_;
  Eigen::Vector3d world_;
};

// DLT on points already shifted so their centroid is the origin.
bool DirectLinearTransform(std::span<const CalibrationPoint> points, const Eigen::Vector3d& shift,
                           PinholeParameters* start, double* condition) {
  const int n = static_cast<int>(points.size());
  Eigen::Vector2d pixel_mean = Eigen::Vector2d::Zero();
  for (const auto& p : points) pixel_mean += p.pixel;
  pixel_mean /= n;
  double pixel_spread = 0, world_spread = 0;
  for (const auto& p : points) {
    pixel_spread += (p.pixel - pixel_mean).norm();
    world_spread += (p.world - shift).norm();
  }
  const double ps = std::sqrt(2.0) * n / pixel_spread, ws = std::sqrt(3.0) * n / world_spread;
  Eigen::MatrixXd a(2 * n, 12);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d w = ws * (points[i].world - shift);
    const Eigen::Vector2d u = ps * (points[i].pixel - pixel_mean);
    const Eigen::Vector4d wh(w.x(), w.y(), w.z(), 1);
    a.row(2 * i) << wh.transpose(), Eigen::RowVector4d::Zero(), -u.x() * wh.transpose();
    a.row(2 * i + 1) << Eigen::RowVector4d::Zero(), wh.transpose(), -u.y() * wh.transpose();
  }
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(a, Eigen::ComputeFullV);
  const auto& sv = svd.singularValues();
  // The null space must be one-dimensional: the second-smallest singular value measures it.
  *condition = sv[10] > 0 ? sv[0] / sv[10] : INFINITY;
  const Eigen::VectorXd h = svd.matrixV().col(11);
  Eigen::Matrix<double, 3, 4> pn;
  pn << h.segment<4>(0).transpose(), h.segment<4>(4).transpose(), h.segment<4>(8).transpose();
  // Undo the normalisations: P = T_image^-1 Pn T_world.
  Eigen::Matrix3d t_image = Eigen::Matrix3d::Identity();
  t_image(0, 0) = t_image(1, 1) = ps;
  t_image(0, 2) = -ps * pixel_mean.x();
  t_image(1, 2) = -ps * pixel_mean.y();
  Eigen::Matrix4d t_world = Eigen::Matrix4d::Identity() * ws;
  t_world(3, 3) = 1;
  Eigen::Matrix<double, 3, 4> p = t_image.inverse() * pn * t_world;
  // Points in front of the camera: the third row must give positive depth at the centroid.
  if (p(2, 3) < 0) p = -p;
  Eigen::Matrix3d m = p.leftCols<3>();
  // RQ decomposition of M = K R via a QR of the reversed transpose.
  Eigen::Matrix3d flip;
  flip << 0, 0, 1, 0, 1, 0, 1, 0, 0;
  Eigen::HouseholderQR<Eigen::Matrix3d> qr((flip * m).transpose());
  Eigen::Matrix3d q = qr.householderQ();
  Eigen::Matrix3d r = qr.matrixQR().triangularView<Eigen::Upper>();
  Eigen::Matrix3d k = flip * r.transpose() * flip;
  Eigen::Matrix3d rot = flip * q.transpose();
  // Make the diagonal of K positive.
  for (int i = 0; i < 3; ++i) {
    if (k(i, i) < 0) {
      k.col(i) *= -1;
      rot.row(i) *= -1;
    }
  }
  const double scale = k(2, 2);
  if (!(std::abs(scale) > 0)) return false;
  Eigen::Vector3d t = k.inverse() * p.col(3);
  k /= scale;
  if (rot.determinant() < 0) return false;
  start->fx = k(0, 0);
  start->fy = k(1, 1);
  start->cx = k(0, 2);
  start->cy = k(1, 2);
  start->rotation_camera_from_world = rot;
  start->translation_camera_from_world = t;  // for the shifted world
  return std::isfinite(start->fx) && start->fx > 0 && start->fy > 0 && t.allFinite();
}

}  // namespace

std::unique_ptr<PinholeModel> FitPinhole(std::span<const CalibrationPoint> points,
                                         cv::Size image_size, const PinholeFitOptions& options,
                                         CalibrationSummary* summary) {
  const auto start_time = std::chrono::steady_clock::now();
  std::string why;
  if (!options.IsValid(&why)) throw InputError("calibration: " + why);
  const std::string what = "pinhole " + options.distortion.ToString() + " fit";
  const int n = static_cast<int>(points.size());
  const int parameters = 4 + options.distortion.FreeCount() + 6;
  if (n < std::max(8, parameters)) {
    throw InputError(
        fmt::format("{}: too few dots: {} (need at least {})", what, n, std::max(8, parameters)));
  }
  internal::CheckPoints(points, what);
  if (DistinctLevels(points).size() < 2) {
    throw InputError(what + ": needs dots on at least 2 plate heights (or a 3-D target)");
  }
  Eigen::Vector3d shift = Eigen::Vector3d::Zero();
  for (const auto& p : points) shift += p.world;
  shift /= n;

  PinholeParameters start;
  double dlt_condition = 0;
  if (options.start) {
    // Warm start: the given camera, its translation for the shifted world.
    start = *options.start;
    start.translation_camera_from_world =
        start.translation_camera_from_world + start.rotation_camera_from_world * shift;
  } else if (!DirectLinearTransform(points, shift, &start, &dlt_condition) ||
             !(dlt_condition <= options.robust.max_condition_number)) {
    throw InputError(fmt::format(
        "{}: the dots cannot determine a pinhole camera (linear start condition number {:.3g})",
        what, dlt_condition));
  }

  double intrinsics[4] = {start.fx, start.fy, start.cx, start.cy};
  double distortion[5] = {0, 0, 0, 0, 0};
  if (options.start) {
    const PinholeDistortion& d = options.distortion;
    distortion[0] = d.k1 ? start.k1 : 0;
    distortion[1] = d.k2 ? start.k2 : 0;
    distortion[2] = d.k3 ? start.k3 : 0;
    distortion[3] = d.p1 ? start.p1 : 0;
    distortion[4] = d.p2 ? start.p2 : 0;
  }
  double rotation[3], translation[3];
  {
    Eigen::Matrix<double, 3, 3, Eigen::ColMajor> r = start.rotation_camera_from_world;
    ceres::RotationMatrixToAngleAxis(r.data(), rotation);
    for (int i = 0; i < 3; ++i) translation[i] = start.translation_camera_from_world[i];
  }
  std::vector<int> fixed;
  const bool free[5] = {options.distortion.k1, options.distortion.k2, options.distortion.k3,
                        options.distortion.p1, options.distortion.p2};
  for (int i = 0; i < 5; ++i) {
    if (!free[i]) fixed.push_back(i);
  }

  CalibrationSummary local;
  local.model = "pinhole " + options.distortion.ToString();
  local.parameter_count = parameters;
  std::vector<bool> inlier(n, true);
  double condition = 0;
  double loss_scale = 0;
  auto project = [&](const CalibrationPoint& p) {
    double r[2];
    PinholeResidual(p.pixel, p.world - shift)(intrinsics, distortion, rotation, translation, r);
    return Eigen::Vector2d(r[0], r[1]);
  };
  int first_round = 0;
  if (options.start) {
    // The start is close: go straight to the robust rounds, scaled by its residuals.
    if (!options.start_inlier.empty()) {
      CHUTELAB_CHECK(static_cast<int>(options.start_inlier.size()) == n,
                     "pinhole fit: one start_inlier flag per point");
      inlier = options.start_inlier;
    }
    std::vector<double> components;
    for (int i = 0; i < n; ++i) {
      if (!inlier[i]) continue;
      const Eigen::Vector2d r = project(points[i]);
      components.push_back(std::abs(r.x()));
      components.push_back(std::abs(r.y()));
    }
    loss_scale =
        std::max(options.robust.loss_scale_sigma * internal::RobustSigma(components), 1e-9);
    first_round = 1;
  }
  for (int round = first_round;; ++round) {
    // Round 0 is plain least squares (the start may be far off); later rounds are robust.
    ceres::Problem problem;
    std::vector<ceres::ResidualBlockId> blocks;
    int used = 0;
    for (int i = 0; i < n; ++i) {
      if (!inlier[i]) continue;
      ++used;
      auto* cost = new ceres::AutoDiffCostFunction<PinholeResidual, 2, 4, 5, 3, 3>(
          new PinholeResidual(points[i].pixel, points[i].world - shift));
      ceres::LossFunction* loss = nullptr;
      if (round > 0 && options.robust.loss == RobustLoss::kHuber) {
        loss = new ceres::HuberLoss(loss_scale);
      } else if (round > 0 && options.robust.loss == RobustLoss::kCauchy) {
        loss = new ceres::CauchyLoss(loss_scale);
      }
      blocks.push_back(
          problem.AddResidualBlock(cost, loss, intrinsics, distortion, rotation, translation));
    }
    if (used < std::max(8, parameters)) {
      throw InputError(
          fmt::format("{}: too few dots left after outlier rejection: {}", what, used));
    }
    if (fixed.size() == 5) {
      problem.SetParameterBlockConstant(distortion);
    } else if (!fixed.empty()) {
      problem.SetManifold(distortion, new ceres::SubsetManifold(5, fixed));
    }
    ceres::Solver::Options solver_options;
    solver_options.linear_solver_type = ceres::DENSE_QR;
    solver_options.max_num_iterations = 200;
    solver_options.function_tolerance = 1e-15;
    solver_options.gradient_tolerance = 1e-15;
    solver_options.parameter_tolerance = 1e-15;
    solver_options.num_threads = 1;
    ceres::Solver::Summary solver_summary;
    ceres::Solve(solver_options, &problem, &solver_summary);
    local.solver_iterations += static_cast<int>(solver_summary.iterations.size());
    local.termination = solver_summary.message;

    std::vector<Eigen::Vector2d> residuals(n);
    for (int i = 0; i < n; ++i) residuals[i] = project(points[i]);
    bool changed = false;
    const double sigma =
        internal::RejectOutliers(residuals, options.robust, &inlier, &local, &changed);
    loss_scale = std::max(options.robust.loss_scale_sigma * sigma, 1e-9);
    local.rejection_rounds = round;
    const bool robust_done = round >= 1 || options.robust.loss == RobustLoss::kNone;
    if ((robust_done && !changed) || round >= options.robust.max_rejection_rounds + 1) {
      // Condition number of the column-normalised Jacobian over the free parameters.
      ceres::CRSMatrix crs;
      ceres::Problem::EvaluateOptions evaluate_options;
      problem.Evaluate(evaluate_options, nullptr, nullptr, nullptr, &crs);
      Eigen::MatrixXd jacobian = Eigen::MatrixXd::Zero(crs.num_rows, crs.num_cols);
      for (int r = 0; r < crs.num_rows; ++r) {
        for (int k = crs.rows[r]; k < crs.rows[r + 1]; ++k)
          jacobian(r, crs.cols[k]) = crs.values[k];
      }
      for (Eigen::Index c = 0; c < jacobian.cols(); ++c) {
        const double norm = jacobian.col(c).norm();
        if (norm > 0) jacobian.col(c) /= norm;
      }
      Eigen::JacobiSVD<Eigen::MatrixXd> svd(jacobian);
      const auto& sv = svd.singularValues();
      condition = sv[sv.size() - 1] > 0 ? sv[0] / sv[sv.size() - 1] : INFINITY;
      break;
    }
  }
  if (!(condition <= options.robust.max_condition_number)) {
    throw InputError(fmt::format(
        "{}: the dots cannot determine the camera (condition number {:.3g} > {:.3g}); add dots "
        "spread over the image and plate heights, or free fewer distortion terms",
        what, condition, options.robust.max_condition_number));
  }

  PinholeParameters p;
  p.fx = intrinsics[0];
  p.fy = intrinsics[1];
  p.cx = intrinsics[2];
  p.cy = intrinsics[3];
  p.k1 = distortion[0];
  p.k2 = distortion[1];
  p.k3 = distortion[2];
  p.p1 = distortion[3];
  p.p2 = distortion[4];
  Eigen::Matrix<double, 3, 3, Eigen::ColMajor> r;
  ceres::AngleAxisToRotationMatrix(rotation, r.data());
  p.rotation_camera_from_world = r;
  // camera = R (world - shift) + t'  =>  t = t' - R shift.
  p.translation_camera_from_world =
      Eigen::Vector3d(translation[0], translation[1], translation[2]) -
      p.rotation_camera_from_world * shift;
  auto model = std::make_unique<PinholeModel>(p);
  internal::FinishFit(model.get(), points, image_size, inlier, condition, start_time, &local,
                      summary);
  return model;
}

namespace internal {
PinholeFitOptions MatchingPinholeOptions(std::size_t matched, std::size_t radial_from,
                                         std::size_t full_from) {
  PinholeFitOptions fit;
  fit.robust.max_rejection_rounds = 2;
  if (matched >= full_from) {
    fit.distortion = {true, true, false, true, true};
  } else if (matched >= radial_from) {
    fit.distortion = {true, false, false, false, false};
  } else {
    fit.distortion = {false, false, false, false, false};
  }
  return fit;
}
}  // namespace internal

}  // namespace chutelab::calibration
