// Soloff polynomial fit: linear least squares in normalised coordinates for the start, then a
// Ceres solve with a robust loss, then rejection of outlier dots and a refit of the inliers.
#include <ceres/ceres.h>
#include <fmt/format.h>

#include <chrono>
#include <cmath>

#include "chutelab/calibration/fit.h"
#include "fit_internal.h"
#include "outliers.h"

namespace chutelab::calibration {
namespace {

// Residual of one point for a model linear in its coefficients: pixel - row . c (x and y).
class LinearPointCost : public ceres::CostFunction {
 public:
  LinearPointCost(const double* row, int terms, const Eigen::Vector2d& pixel)
      : row_(row, row + terms), pixel_(pixel) {
    set_num_residuals(2);
    mutable_parameter_block_sizes()->push_back(terms);
    mutable_parameter_block_sizes()->push_back(terms);
  }
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    const int n = static_cast<int>(row_.size());
    double u = 0, v = 0;
    for (int t = 0; t < n; ++t) {
      u += row_[t] * parameters[0][t];
      v += row_[t] * parameters[1][t];
    }
    residuals[0] = u - pixel_.x();
    residuals[1] = v - pixel_.y();
    if (jacobians) {
      if (jacobians[0]) {
        for (int t = 0; t < n; ++t) {
          jacobians[0][t] = row_[t];
          jacobians[0][n + t] = 0;
        }
      }
      if (jacobians[1]) {
        for (int t = 0; t < n; ++t) {
          jacobians[1][t] = 0;
          jacobians[1][n + t] = row_[t];
        }
      }
    }
    return true;
  }

 private:
  std::vector<double> row_;
  Eigen::Vector2d pixel_;
};

ceres::LossFunction* MakeLoss(RobustLoss loss, double scale) {
  switch (loss) {
    case RobustLoss::kHuber:
      return new ceres::HuberLoss(scale);
    case RobustLoss::kCauchy:
      return new ceres::CauchyLoss(scale);
    case RobustLoss::kNone:
      break;
  }
  return nullptr;
}

}  // namespace

std::unique_ptr<SoloffModel> FitSoloff(std::span<const CalibrationPoint> points,
                                       cv::Size image_size, const SoloffFitOptions& options,
                                       CalibrationSummary* summary) {
  const auto start_time = std::chrono::steady_clock::now();
  std::string why;
  if (!options.IsValid(&why)) throw InputError("calibration: " + why);
  const SoloffOrders& orders = options.orders;
  const auto terms = SoloffTerms(orders);
  const int m = static_cast<int>(terms.size());
  const int n = static_cast<int>(points.size());
  const std::string what = "soloff " + orders.ToString() + " fit";
  if (n < m + 3) {
    throw InputError(
        fmt::format("{}: too few dots: {} for {} terms (need at least {})", what, n, m, m + 3));
  }
  internal::CheckPoints(points, what);
  const std::vector<double> levels = DistinctLevels(points);
  if (static_cast<int>(levels.size()) < orders.z + 1) {
    throw InputError(fmt::format(
        "{}: too few plate heights for Z order {}: {} distinct Z level(s), need at least {}", what,
        orders.z, levels.size(), orders.z + 1));
  }

  // Normalisation: the bounding box of the points maps onto [-1, 1] per axis.
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(1e300), hi = -lo;
  for (const auto& p : points) {
    lo = lo.cwiseMin(p.world);
    hi = hi.cwiseMax(p.world);
  }
  const Eigen::Vector3d centre = 0.5 * (lo + hi);
  Eigen::Vector3d scale = 0.5 * (hi - lo);
  for (int axis = 0; axis < 3; ++axis) {
    if (!(scale[axis] > 0)) scale[axis] = 1.0;
  }

  SoloffModel model(orders, centre, scale, Eigen::VectorXd::Zero(m), Eigen::VectorXd::Zero(m));
  Eigen::MatrixXd design(n, m);
  {
    std::vector<double> row(m);
    for (int i = 0; i < n; ++i) {
      model.DesignRow(points[i].world, row.data());
      for (int t = 0; t < m; ++t) design(i, t) = row[t];
    }
  }

  std::vector<bool> inlier(n, true);
  if (!options.start_inlier.empty()) {
    CHUTELAB_CHECK(static_cast<int>(options.start_inlier.size()) == n,
                   "soloff fit: one start_inlier flag per point");
    inlier = options.start_inlier;
  }
  CalibrationSummary local;
  local.model = "soloff " + orders.ToString();
  local.parameter_count = 2 * m;
  Eigen::VectorXd cx, cy;
  double condition = 0;
  for (int round = 0;; ++round) {
    std::vector<int> used;
    for (int i = 0; i < n; ++i) {
      if (inlier[i]) used.push_back(i);
    }
    if (static_cast<int>(used.size()) < m + 3) {
      throw InputError(
          fmt::format("{}: too few dots left after outlier rejection: {}", what, used.size()));
    }
    Eigen::MatrixXd a(used.size(), m);
    Eigen::MatrixXd b(used.size(), 2);
    for (std::size_t r = 0; r < used.size(); ++r) {
      a.row(r) = design.row(used[r]);
      b.row(r) = points[used[r]].pixel.transpose();
    }
    // Linear start, and the condition number of the normalised design.
    Eigen::BDCSVD<Eigen::MatrixXd> svd(a, Eigen::ComputeThinU | Eigen::ComputeThinV);
    const auto& sv = svd.singularValues();
    condition = sv[sv.size() - 1] > 0 ? sv[0] / sv[sv.size() - 1] : INFINITY;
    if (!(condition <= options.robust.max_condition_number)) {
      throw InputError(fmt::format(
          "{}: the dots cannot determine the model (condition number {:.3g} > {:.3g}); add dots "
          "spread over the image and plate heights, or lower the orders",
          what, condition, options.robust.max_condition_number));
    }
    const Eigen::MatrixXd solution = svd.solve(b);
    cx = solution.col(0);
    cy = solution.col(1);

    // Robust refinement with Ceres.
    std::vector<double> components;
    const Eigen::MatrixXd residual = a * solution - b;
    for (Eigen::Index r = 0; r < residual.rows(); ++r) {
      components.push_back(std::abs(residual(r, 0)));
      components.push_back(std::abs(residual(r, 1)));
    }
    const double sigma0 = internal::RobustSigma(components);
    if (options.robust.loss != RobustLoss::kNone && sigma0 > 0) {
      ceres::Problem::Options problem_options;
      ceres::Problem problem(problem_options);
      const double loss_scale = options.robust.loss_scale_sigma * sigma0;
      std::vector<double> row(m);
      for (int i : used) {
        for (int t = 0; t < m; ++t) row[t] = design(i, t);
        problem.AddResidualBlock(new LinearPointCost(row.data(), m, points[i].pixel),
                                 MakeLoss(options.robust.loss, loss_scale), cx.data(), cy.data());
      }
      ceres::Solver::Options solver_options;
      // The normal equations square the condition number: use them (much faster than QR for
      // a few dozen coefficients and thousands of dots) only while that loses at most 8 of the
      // 16 digits.
      solver_options.linear_solver_type =
          condition < 1e4 ? ceres::DENSE_NORMAL_CHOLESKY : ceres::DENSE_QR;
      solver_options.max_num_iterations = 50;
      solver_options.function_tolerance = 1e-14;
      solver_options.gradient_tolerance = 1e-14;
      solver_options.parameter_tolerance = 1e-14;
      solver_options.num_threads = 1;
      ceres::Solver::Summary solver_summary;
      ceres::Solve(solver_options, &problem, &solver_summary);
      local.solver_iterations += static_cast<int>(solver_summary.iterations.size());
      local.termination = solver_summary.message;
    } else {
      local.termination = "linear least squares (no robust loss)";
    }

    // Outlier rejection on the refined residuals.
    model = SoloffModel(orders, centre, scale, cx, cy);
    std::vector<Eigen::Vector2d> residuals(n);
    for (int i = 0; i < n; ++i) residuals[i] = model.Project(points[i].world) - points[i].pixel;
    bool changed = false;
    internal::RejectOutliers(residuals, options.robust, &inlier, &local, &changed);
    local.rejection_rounds = round;
    if (!changed || round >= options.robust.max_rejection_rounds) break;
  }

  auto result = std::make_unique<SoloffModel>(orders, centre, scale, cx, cy);
  internal::FinishFit(result.get(), points, image_size, inlier, condition, start_time, &local,
                      summary);
  return result;
}

}  // namespace chutelab::calibration
