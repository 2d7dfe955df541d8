// A pinhole camera with Brown-Conrady radial (k1, k2, k3) and tangential (p1, p2) distortion.
//   camera = rotation_camera_from_world * world + translation_camera_from_world
//   (a, b) = (camera.x / camera.z, camera.y / camera.z), r^2 = a^2 + b^2
//   a' = a (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 a b + p2 (r^2 + 2 a^2)
//   b' = b (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 b^2) + 2 p2 a b
//   pixel = (fx a' + cx, fy b' + cy)
#pragma once

#include <Eigen/Core>

#include <memory>
#include <string>

#include "chutelab/calibration/camera_model.h"

namespace chutelab::calibration {

struct PinholeParameters {
  double fx = 2000, fy = 2000, cx = 511.5, cy = 511.5;  // px
  double k1 = 0, k2 = 0, k3 = 0, p1 = 0, p2 = 0;
  Eigen::Matrix3d rotation_camera_from_world = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation_camera_from_world = Eigen::Vector3d::Zero();  // metres
};

class PinholeModel : public CameraModel {
 public:
  explicit PinholeModel(const PinholeParameters& parameters) : parameters_(parameters) {}

  Eigen::Vector2d Project(const Eigen::Vector3d& world) const override;
  Eigen::Matrix<double, 2, 3> ProjectJacobian(const Eigen::Vector3d& world) const override;
  Eigen::Vector2d ProjectWithJacobian(const Eigen::Vector3d& world,
                                      Eigen::Matrix<double, 2, 3>* jacobian) const override;
  std::string Kind() const override { return "pinhole"; }
  std::unique_ptr<CameraModel> Clone() const override;

  const PinholeParameters& parameters() const { return parameters_; }
  // Camera-frame z (metres): positive in front of the camera.
  double Depth(const Eigen::Vector3d& world) const;

 private:
  PinholeParameters parameters_;
};

}  // namespace chutelab::calibration
