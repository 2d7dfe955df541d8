// A TRUE camera for making synthetic data: a pinhole with Brown-Conrady distortion, written
// independently of the fitted models in chutelab_calibration so tests compare a fit against an
// exact truth.
//   camera = rotation_camera_from_world * world + translation_camera_from_world
//   (a, b) = camera.xy / camera.z; r^2 = a^2 + b^2; radial = 1 + k1 r^2 + k2 r^4 + k3 r^6
//   a' = a radial + 2 p1 a b + p2 (r^2 + 2 a^2);  b' = b radial + p1 (r^2 + 2 b^2) + 2 p2 a b
//   pixel = (fx a' + cx, fy b' + cy), origin at the centre of the top-left pixel, y down.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <string>
#include <vector>

namespace chutelab::synth {

struct PinholeCamera {
  std::string name = "cam";
  cv::Size image_size{1024, 1024};
  double fx = 2000, fy = 2000, cx = 511.5, cy = 511.5;  // px
  double k1 = 0, k2 = 0, k3 = 0, p1 = 0, p2 = 0;        // Brown-Conrady distortion
  Eigen::Matrix3d rotation_camera_from_world = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation_camera_from_world = Eigen::Vector3d::Zero();  // metres
  Eigen::Vector2d Project(const Eigen::Vector3d& world) const;  // exact, with distortion
  double Depth(const Eigen::Vector3d& world) const;             // camera-frame z (metres)
  // Camera centre in world coordinates (metres).
  Eigen::Vector3d Centre() const;
  // True if `world` is in front of the camera and projects inside the image, `margin_px` from
  // the border.
  bool Sees(const Eigen::Vector3d& world, double margin_px = 0) const;
  // A camera at `eye` looking at `target`, image "up" towards `up`; principal point at the
  // image centre, no distortion.
  static PinholeCamera LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target,
                              const Eigen::Vector3d& up, double focal_px, cv::Size size);
};

// Three oblique cameras around a measurement volume, looking down the world -Z axis towards
// `volume_centre` from `distance_m` away, 25 degrees off the Z axis at azimuths 0, 120 and 240
// degrees (image up towards +Y), for PTV tests. Names cam1..cam3; no distortion.
std::vector<PinholeCamera> MakeThreeCameraRig(const Eigen::Vector3d& volume_centre,
                                              double distance_m, double focal_px, cv::Size size);

}  // namespace chutelab::synth
