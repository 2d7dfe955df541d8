#include "chutelab/synth/camera.h"

#include <Eigen/Geometry>

#include <cmath>
#include <numbers>

namespace chutelab::synth {

Eigen::Vector2d PinholeCamera::Project(const Eigen::Vector3d& world) const {
  const Eigen::Vector3d c = rotation_camera_from_world * world + translation_camera_from_world;
  const double a = c.x() / c.z(), b = c.y() / c.z();
  const double r2 = a * a + b * b;
  const double radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2;
  const double ad = a * radial + 2 * p1 * a * b + p2 * (r2 + 2 * a * a);
  const double bd = b * radial + p1 * (r2 + 2 * b * b) + 2 * p2 * a * b;
  return {fx * ad + cx, fy * bd + cy};
}

double PinholeCamera::Depth(const Eigen::Vector3d& world) const {
  return (rotation_camera_from_world * world + translation_camera_from_world).z();
}

Eigen::Vector3d PinholeCamera::Centre() const {
  return -rotation_camera_from_world.transpose() * translation_camera_from_world;
}

bool PinholeCamera::Sees(const Eigen::Vector3d& world, double margin_px) const {
  if (Depth(world) <= 0) return false;
  const Eigen::Vector2d p = Project(world);
  return p.x() >= -0.5 + margin_px && p.y() >= -0.5 + margin_px &&
         p.x() <= image_size.width - 0.5 - margin_px &&
         p.y() <= image_size.height - 0.5 - margin_px;
}

PinholeCamera PinholeCamera::LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target,
                                    const Eigen::Vector3d& up, double focal_px, cv::Size size) {
  PinholeCamera camera;
  const Eigen::Vector3d z = (target - eye).normalized();
  // Image y points down, i.e. away from `up` within the image plane.
  const Eigen::Vector3d y = -(up - up.dot(z) * z).normalized();
  const Eigen::Vector3d x = y.cross(z);
  camera.rotation_camera_from_world.row(0) = x.transpose();
  camera.rotation_camera_from_world.row(1) = y.transpose();
  camera.rotation_camera_from_world.row(2) = z.transpose();
  camera.translation_camera_from_world = -camera.rotation_camera_from_world * eye;
  camera.image_size = size;
  camera.fx = camera.fy = focal_px;
  camera.cx = 0.5 * (size.width - 1);
  camera.cy = 0.5 * (size.height - 1);
  return camera;
}

std::vector<PinholeCamera> MakeThreeCameraRig(const Eigen::Vector3d& volume_centre,
                                              double distance_m, double focal_px, cv::Size size) {
  constexpr double kTilt = 25.0 * std::numbers::pi / 180.0;
  std::vector<PinholeCamera> rig;
  for (int i = 0; i < 3; ++i) {
    const double azimuth = 2.0 * std::numbers::pi * i / 3.0;
    const Eigen::Vector3d direction(std::sin(kTilt) * std::cos(azimuth),
                                    std::sin(kTilt) * std::sin(azimuth), std::cos(kTilt));
    PinholeCamera camera =
        PinholeCamera::LookAt(volume_centre + distance_m * direction, volume_centre,
                              Eigen::Vector3d::UnitY(), focal_px, size);
    camera.name = "cam" + std::to_string(i + 1);
    rig.push_back(camera);
  }
  return rig;
}

}  // namespace chutelab::synth
