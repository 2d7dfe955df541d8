// Lines of sight and N-camera triangulation for any CameraModel.
#include "chutelab/calibration/camera_model.h"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <limits>

#include "chutelab/core/error.h"

namespace chutelab::calibration {

bool CalibratedVolume::Contains(const Eigen::Vector3d& world, double margin_m) const {
  return (world.array() >= min.array() - margin_m).all() &&
         (world.array() <= max.array() + margin_m).all();
}

void CameraModel::set_volume(const CalibratedVolume& volume) {
  volume_ = volume;
  linear_.setZero();
  // Direct linear transform on a 5x5x5 lattice over the volume (a flat axis is widened).
  const double scale = std::max(volume.Extent().norm(), 1e-9);
  Eigen::Vector3d lo = volume.min, hi = volume.max;
  for (int axis = 0; axis < 3; ++axis) {
    if (hi[axis] - lo[axis] < 1e-3 * scale) {
      lo[axis] -= 0.05 * scale;
      hi[axis] += 0.05 * scale;
    }
  }
  const Eigen::Vector3d centre = 0.5 * (lo + hi), half = 0.5 * (hi - lo);
  std::vector<std::pair<Eigen::Vector3d, Eigen::Vector2d>> samples;
  for (int i = 0; i < 5; ++i) {
    for (int j = 0; j < 5; ++j) {
      for (int k = 0; k < 5; ++k) {
        const Eigen::Vector3d u((i - 2) / 2.0, (j - 2) / 2.0, (k - 2) / 2.0);
        const Eigen::Vector3d w = centre + half.cwiseProduct(u);
        const Eigen::Vector2d p = Project(w);
        if (p.allFinite()) samples.push_back({u, p});
      }
    }
  }
  if (samples.size() < 20) return;
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const auto& s : samples) mean += s.second;
  mean /= static_cast<double>(samples.size());
  double spread = 0;
  for (const auto& s : samples) spread += (s.second - mean).norm();
  spread = std::max(spread / samples.size(), 1e-9);
  Eigen::MatrixXd a(2 * samples.size(), 12);
  for (std::size_t r = 0; r < samples.size(); ++r) {
    const Eigen::Vector4d wh(samples[r].first.x(), samples[r].first.y(), samples[r].first.z(), 1);
    const Eigen::Vector2d q = (samples[r].second - mean) / spread;
    a.row(2 * r) << wh.transpose(), Eigen::RowVector4d::Zero(), -q.x() * wh.transpose();
    a.row(2 * r + 1) << Eigen::RowVector4d::Zero(), wh.transpose(), -q.y() * wh.transpose();
  }
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(a, Eigen::ComputeFullV);
  const Eigen::VectorXd h = svd.matrixV().col(11);
  Eigen::Matrix<double, 3, 4> pn;
  pn << h.segment<4>(0).transpose(), h.segment<4>(4).transpose(), h.segment<4>(8).transpose();
  // Undo the normalisations: pixel = mean + spread q; u = (w - centre) / half.
  Eigen::Matrix3d image_from_normalised = Eigen::Matrix3d::Identity();
  image_from_normalised(0, 0) = image_from_normalised(1, 1) = spread;
  image_from_normalised(0, 2) = mean.x();
  image_from_normalised(1, 2) = mean.y();
  Eigen::Matrix4d normalised_from_world = Eigen::Matrix4d::Identity();
  for (int axis = 0; axis < 3; ++axis) {
    normalised_from_world(axis, axis) = 1 / half[axis];
    normalised_from_world(axis, 3) = -centre[axis] / half[axis];
  }
  const Eigen::Matrix<double, 3, 4> p = image_from_normalised * pn * normalised_from_world;
  if (p.allFinite()) linear_ = p;
}

Eigen::Vector2d CameraModel::ProjectWithJacobian(const Eigen::Vector3d& world,
                                                 Eigen::Matrix<double, 2, 3>* jacobian) const {
  if (jacobian) *jacobian = ProjectJacobian(world);
  return Project(world);
}

namespace {

// A length that sets the scale of the volume (metres), never zero.
double VolumeScale(const CalibratedVolume& volume) {
  const double extent = volume.Extent().norm();
  return extent > 0 ? extent : 1.0;
}

// Direction of the viewing ray at `world`: the null space of the 2x3 projection Jacobian.
Eigen::Vector3d RayDirection(const Eigen::Matrix<double, 2, 3>& jacobian) {
  const Eigen::Vector3d d = jacobian.row(0).transpose().cross(jacobian.row(1).transpose());
  const double norm = d.norm();
  return norm > 0 ? Eigen::Vector3d(d / norm) : Eigen::Vector3d::UnitZ();
}

// Solves Project(w) = pixel for the two world coordinates other than `depth_axis`, with
// w[depth_axis] fixed; `*world` holds the start and receives the solution.
bool SolveAtDepth(const CameraModel& model, const Eigen::Vector2d& pixel, int depth_axis,
                  double tolerance_m, Eigen::Vector3d* world) {
  const int a0 = depth_axis == 0 ? 1 : 0;
  const int a1 = depth_axis == 2 ? 1 : 2;
  for (int iteration = 0; iteration < 50; ++iteration) {
    Eigen::Matrix<double, 2, 3> jacobian;
    const Eigen::Vector2d residual = model.ProjectWithJacobian(*world, &jacobian) - pixel;
    Eigen::Matrix2d j2;
    j2.col(0) = jacobian.col(a0);
    j2.col(1) = jacobian.col(a1);
    const double det = j2.determinant();
    if (!std::isfinite(det) || std::abs(det) < 1e-300) return false;
    const Eigen::Vector2d step = j2.inverse() * residual;
    if (!step.allFinite()) return false;
    (*world)[a0] -= step[0];
    (*world)[a1] -= step[1];
    if (step.norm() < tolerance_m) return true;
  }
  return false;
}

}  // namespace

LineOfSight ComputeLineOfSight(const CameraModel& model, const Eigen::Vector2d& pixel) {
  return ComputeLineOfSight(model, pixel, 7);
}

LineOfSight ComputeLineOfSight(const CameraModel& model, const Eigen::Vector2d& pixel,
                               int sample_count, double margin_m) {
  CHUTELAB_CHECK(sample_count >= 2, "line of sight needs at least two depths");
  CHUTELAB_CHECK(margin_m >= 0, "line of sight margin must be >= 0");
  const CalibratedVolume& volume = model.volume();
  const double scale = VolumeScale(volume);
  const double tolerance_m = 1e-13 * scale;
  const Eigen::Vector3d centre = volume.Centre();

  // Start: the linearised ray through the volume centre.
  Eigen::Matrix<double, 2, 3> jacobian;
  const Eigen::Vector2d centre_pixel = model.ProjectWithJacobian(centre, &jacobian);
  Eigen::Vector3d direction = RayDirection(jacobian);
  int depth_axis = 0;
  direction.cwiseAbs().maxCoeff(&depth_axis);
  Eigen::Vector3d start =
      centre + jacobian.completeOrthogonalDecomposition().solve(pixel - centre_pixel);

  double lo = volume.min[depth_axis] - margin_m, hi = volume.max[depth_axis] + margin_m;
  if (hi - lo <= 1e-9 * scale) {  // flat volume: sample a band around it
    lo -= 0.5 * scale;
    hi += 0.5 * scale;
  }

  LineOfSight line;
  line.converged = true;
  // Solve from the middle outwards so each start is close to its solution.
  std::vector<double> depths(sample_count);
  for (int s = 0; s < sample_count; ++s) depths[s] = lo + (hi - lo) * s / (sample_count - 1);
  std::vector<Eigen::Vector3d> solved(sample_count);
  const int middle = sample_count / 2;
  for (int pass = 0; pass < 2; ++pass) {
    Eigen::Vector3d guess = pass == 0 ? start : solved[middle];
    const int first = middle, last = pass == 0 ? sample_count : -1, step = pass == 0 ? 1 : -1;
    for (int s = pass == 0 ? first : first - 1; s != last; s += step) {
      Eigen::Vector3d w = guess;
      if (std::abs(direction[depth_axis]) > 0) {
        w += direction * ((depths[s] - w[depth_axis]) / direction[depth_axis]);
      }
      w[depth_axis] = depths[s];
      if (!SolveAtDepth(model, pixel, depth_axis, tolerance_m, &w)) line.converged = false;
      solved[s] = w;
      guess = w;
    }
  }
  line.samples = solved;

  // Fitted line: centroid and principal axis of the samples.
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : solved) mean += p;
  mean /= sample_count;
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (const auto& p : solved) scatter += (p - mean) * (p - mean).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eigen(scatter);
  Eigen::Vector3d axis = eigen.eigenvectors().col(2);
  if (axis[depth_axis] < 0) axis = -axis;
  line.point = mean;
  line.direction = axis.normalized();
  for (const auto& p : solved) {
    const Eigen::Vector3d d = p - mean;
    line.max_deviation_m =
        std::max(line.max_deviation_m, (d - d.dot(line.direction) * line.direction).norm());
  }
  if (!line.point.allFinite() || !line.direction.allFinite()) {
    line.converged = false;
    line.point = centre;
    line.direction = direction;
  }
  return line;
}

namespace {

struct GaussNewtonResult {
  Eigen::Vector3d world;
  double sum_sq_px = 0;
  Eigen::Matrix3d normal;  // J^T J at the solution
  bool converged = false;
};

// Image-space Gauss-Newton. Stops when the step moves the images by less than
// `tolerance_px` in total (or the world point by less than `tolerance_m`): the step is applied,
// and the residual after it taken from the linearisation (exact to second order in the step,
// which is then far below anything that matters), so no further evaluation is needed.
GaussNewtonResult GaussNewton(std::span<const CameraModel* const> cameras,
                              std::span<const Eigen::Vector2d> pixels, Eigen::Vector3d world,
                              double tolerance_m, double tolerance_px) {
  GaussNewtonResult result;
  const double tolerance_px_sq = tolerance_px * tolerance_px;
  for (int iteration = 0; iteration < 30; ++iteration) {
    Eigen::Matrix3d normal = Eigen::Matrix3d::Zero();
    Eigen::Vector3d gradient = Eigen::Vector3d::Zero();
    double sum_sq = 0;
    for (std::size_t c = 0; c < cameras.size(); ++c) {
      Eigen::Matrix<double, 2, 3> jacobian;
      const Eigen::Vector2d residual =
          cameras[c]->ProjectWithJacobian(world, &jacobian) - pixels[c];
      normal.noalias() += jacobian.transpose() * jacobian;
      gradient.noalias() += jacobian.transpose() * residual;
      sum_sq += residual.squaredNorm();
    }
    result.normal = normal;
    result.sum_sq_px = sum_sq;
    result.world = world;
    const Eigen::Vector3d step = normal.ldlt().solve(gradient);
    if (!step.allFinite()) return result;
    world -= step;
    // |J step|^2 summed over the cameras: how far the step moves the images.
    const double moved_sq = step.dot(normal * step);
    if (moved_sq < tolerance_px_sq || step.norm() < tolerance_m) {
      result.world = world;
      // |r - J step|^2 = |r|^2 - 2 step.g + step.N.step with N step = g.
      result.sum_sq_px = std::max(0.0, sum_sq - step.dot(gradient));
      result.converged = std::isfinite(sum_sq);
      return result;
    }
  }
  return result;
}

}  // namespace

TriangulatedPoint Triangulate(std::span<const CameraModel* const> cameras,
                              std::span<const Eigen::Vector2d> pixels) {
  CHUTELAB_CHECK(cameras.size() >= 2, "triangulation needs at least two cameras");
  CHUTELAB_CHECK(cameras.size() == pixels.size(), "one pixel per camera");
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  double scale = 0;
  for (const CameraModel* camera : cameras) {
    centre += camera->volume().Centre();
    scale = std::max(scale, VolumeScale(camera->volume()));
  }
  centre /= static_cast<double>(cameras.size());
  const double tolerance_m = 1e-9 * scale;  // 0.1 um in a 0.1 m volume
  // Converged once a step moves the images by less than this (px, all cameras together): the
  // point is then off its optimum by a second-order amount, ~1e-6 px.
  constexpr double kTolerancePx = 1e-3;

  // Start: least-squares intersection of the rays of each camera's linear (projective)
  // approximation, x (P3 . w) = P1 . w and y (P3 . w) = P2 . w; else the volume centre (where the
  // first Gauss-Newton step is the intersection of rays linearised there). If that does not
  // settle near the volume, start again from the intersection of the exact (Newton) lines of
  // sight.
  Eigen::Vector3d start = centre;
  {
    Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
    Eigen::Vector3d b = Eigen::Vector3d::Zero();
    bool usable = true;
    for (std::size_t c = 0; c < cameras.size() && usable; ++c) {
      const Eigen::Matrix<double, 3, 4>& p = cameras[c]->linear_approximation();
      usable = !p.isZero(0);
      // Rows scaled by 1 / depth at the centre so each is in pixels.
      const double depth = p.row(2).head<3>().dot(centre) + p(2, 3);
      usable = usable && std::abs(depth) > 1e-300;
      for (int axis = 0; axis < 2 && usable; ++axis) {
        const Eigen::Matrix<double, 1, 4> row = (pixels[c][axis] * p.row(2) - p.row(axis)) / depth;
        a.noalias() += row.head<3>().transpose() * row.head<3>();
        b.noalias() -= row.head<3>().transpose() * row(3);
      }
    }
    if (usable) {
      const Eigen::Vector3d w = a.ldlt().solve(b);
      if (w.allFinite() && (w - centre).norm() < 2 * scale) start = w;
    }
  }
  GaussNewtonResult fit = GaussNewton(cameras, pixels, start, tolerance_m, kTolerancePx);
  const bool near_volume = (fit.world - centre).norm() < 2 * scale;
  if (!fit.converged || !near_volume) {
    Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
    Eigen::Vector3d b = Eigen::Vector3d::Zero();
    for (std::size_t c = 0; c < cameras.size(); ++c) {
      const LineOfSight line = ComputeLineOfSight(*cameras[c], pixels[c], 3);
      const Eigen::Matrix3d projector =
          Eigen::Matrix3d::Identity() - line.direction * line.direction.transpose();
      a += projector;
      b += projector * line.point;
    }
    const Eigen::Vector3d ray_start = a.ldlt().solve(b);
    if (ray_start.allFinite()) {
      GaussNewtonResult second = GaussNewton(cameras, pixels, ray_start, tolerance_m, kTolerancePx);
      if (second.converged || !fit.converged) fit = second;
    }
  }

  TriangulatedPoint point;
  point.world = fit.world;
  point.converged = fit.converged && fit.world.allFinite();
  point.rms_residual_px = std::sqrt(fit.sum_sq_px / (2.0 * static_cast<double>(cameras.size())));
  if (point.converged) {
    // Closed-form 3x3 inverse; singular (rank < 3 to working precision) is not converged.
    const double determinant = fit.normal.determinant();
    const double norm = fit.normal.norm();
    if (determinant > 3 * std::numeric_limits<double>::epsilon() * norm * norm * norm) {
      point.covariance = fit.normal.inverse();
    } else {
      point.converged = false;
    }
  }
  // Calibration dots lie on the volume's faces; points triangulated a hair outside (noise) are
  // still inside, within 0.2 % of the volume diagonal.
  point.inside_volume = point.converged;
  for (const CameraModel* camera : cameras) {
    const double margin = 2e-3 * VolumeScale(camera->volume());
    if (!camera->volume().Contains(point.world, margin)) point.inside_volume = false;
  }
  if (!point.converged) {
    point.rms_residual_px = std::isfinite(point.rms_residual_px) ? point.rms_residual_px : -1;
  }
  return point;
}

}  // namespace chutelab::calibration
