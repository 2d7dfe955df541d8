#include "chutelab/calibration/pinhole.h"

#include <Eigen/Dense>

namespace chutelab::calibration {

std::unique_ptr<CameraModel> PinholeModel::Clone() const {
  return std::make_unique<PinholeModel>(*this);
}

double PinholeModel::Depth(const Eigen::Vector3d& world) const {
  return (parameters_.rotation_camera_from_world * world +
          parameters_.translation_camera_from_world)
      .z();
}

Eigen::Vector2d PinholeModel::Project(const Eigen::Vector3d& world) const {
  return ProjectWithJacobian(world, nullptr);
}

Eigen::Matrix<double, 2, 3> PinholeModel::ProjectJacobian(const Eigen::Vector3d& world) const {
  Eigen::Matrix<double, 2, 3> jacobian;
  ProjectWithJacobian(world, &jacobian);
  return jacobian;
}

Eigen::Vector2d PinholeModel::ProjectWithJacobian(const Eigen::Vector3d& world,
                                                  Eigen::Matrix<double, 2, 3>* jacobian) const {
  const PinholeParameters& p = parameters_;
  const Eigen::Vector3d c = p.rotation_camera_from_world * world + p.translation_camera_from_world;
  const double inv_z = 1.0 / c.z();
  const double a = c.x() * inv_z, b = c.y() * inv_z;
  const double r2 = a * a + b * b;
  const double f = 1 + r2 * (p.k1 + r2 * (p.k2 + r2 * p.k3));
  const double ad = a * f + 2 * p.p1 * a * b + p.p2 * (r2 + 2 * a * a);
  const double bd = b * f + p.p1 * (r2 + 2 * b * b) + 2 * p.p2 * a * b;
  if (jacobian) {
    const double df = p.k1 + r2 * (2 * p.k2 + 3 * p.k3 * r2);  // d f / d r^2
    Eigen::Matrix2d d_distorted;
    d_distorted(0, 0) = f + 2 * a * a * df + 2 * p.p1 * b + 6 * p.p2 * a;
    d_distorted(0, 1) = 2 * a * b * df + 2 * p.p1 * a + 2 * p.p2 * b;
    d_distorted(1, 0) = d_distorted(0, 1);
    d_distorted(1, 1) = f + 2 * b * b * df + 6 * p.p1 * b + 2 * p.p2 * a;
    Eigen::Matrix<double, 2, 3> d_ab;
    d_ab << inv_z, 0, -a * inv_z, 0, inv_z, -b * inv_z;
    const Eigen::Matrix2d focal = Eigen::Vector2d(p.fx, p.fy).asDiagonal();
    *jacobian = focal * d_distorted * d_ab * p.rotation_camera_from_world;
  }
  return {p.fx * ad + p.cx, p.fy * bd + p.cy};
}

}  // namespace chutelab::calibration
