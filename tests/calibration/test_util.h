// Synthetic calibration set-ups shared by the calibration tests.
#pragma once

#include <Eigen/Core>

#include <random>
#include <vector>

#include "chutelab/calibration/fit.h"
#include "chutelab/calibration/pinhole.h"
#include "chutelab/synth/camera.h"

namespace chutelab::calibration::testing {

// The measurement volume of the synthetic rig (metres): 0.1 x 0.1 x 0.03.
inline Eigen::Vector3d VolumeHalf() { return {0.05, 0.05, 0.015}; }
inline constexpr double kDistance = 0.5;
inline constexpr double kFocal = 4000;

// Three oblique cameras with real distortion (a few px at the corners).
inline std::vector<synth::PinholeCamera> DistortedRig() {
  auto rig = synth::MakeThreeCameraRig(Eigen::Vector3d::Zero(), kDistance, kFocal, {1024, 1024});
  const double k1[3] = {-0.25, 0.15, -0.1}, k2[3] = {0.1, 0.0, 0.3};
  for (int i = 0; i < 3; ++i) {
    rig[i].k1 = k1[i];
    rig[i].k2 = k2[i];
    rig[i].p1 = 2e-4 * (i - 1);
    rig[i].p2 = 1e-4;
    rig[i].cx += 3.5 * (i - 1);
    rig[i].cy -= 2.0 * i;
  }
  return rig;
}

// Dots of a plate grid (pitch 5 mm over the volume's X-Y extent) at `levels` heights spanning
// the volume, as seen by `camera`; optional Gaussian noise on the dot centres.
inline std::vector<CalibrationPoint> PlatePoints(const synth::PinholeCamera& camera, int levels,
                                                 double noise_px = 0, unsigned seed = 1) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0, noise_px);
  const Eigen::Vector3d half = VolumeHalf();
  std::vector<CalibrationPoint> points;
  for (int level = 0; level < levels; ++level) {
    const double z = levels == 1 ? 0.0 : -half.z() + 2 * half.z() * level / (levels - 1);
    for (int i = -10; i <= 10; ++i) {
      for (int j = -10; j <= 10; ++j) {
        const Eigen::Vector3d world(0.005 * i, 0.005 * j, z);
        if (!camera.Sees(world, 5)) continue;
        Eigen::Vector2d pixel = camera.Project(world);
        if (noise_px > 0) pixel += Eigen::Vector2d(noise(rng), noise(rng));
        points.push_back({pixel, world});
      }
    }
  }
  return points;
}

// Uniform random points inside the volume (shrunk by `inset`), seen by every camera.
inline std::vector<Eigen::Vector3d> HeldOutPoints(const std::vector<synth::PinholeCamera>& rig,
                                                  int count, double inset = 0.9,
                                                  unsigned seed = 7) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-inset, inset);
  std::vector<Eigen::Vector3d> points;
  while (static_cast<int>(points.size()) < count) {
    const Eigen::Vector3d w = VolumeHalf().cwiseProduct(Eigen::Vector3d(u(rng), u(rng), u(rng)));
    bool seen = true;
    for (const auto& camera : rig) seen = seen && camera.Sees(w, 5);
    if (seen) points.push_back(w);
  }
  return points;
}

inline PinholeParameters ToParameters(const synth::PinholeCamera& c) {
  PinholeParameters p;
  p.fx = c.fx;
  p.fy = c.fy;
  p.cx = c.cx;
  p.cy = c.cy;
  p.k1 = c.k1;
  p.k2 = c.k2;
  p.k3 = c.k3;
  p.p1 = c.p1;
  p.p2 = c.p2;
  p.rotation_camera_from_world = c.rotation_camera_from_world;
  p.translation_camera_from_world = c.translation_camera_from_world;
  return p;
}

}  // namespace chutelab::calibration::testing
