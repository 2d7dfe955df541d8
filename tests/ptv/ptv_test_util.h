// Shared fixtures for the PTV tests: a three-camera rig (true synth cameras plus Soloff models
// fitted to exact projections of a 3-D grid), rendering of tracer frames, and truth matching.
#pragma once

#include <Eigen/Core>

#include <memory>
#include <vector>

#include "chutelab/calibration/camera_model.h"
#include "chutelab/calibration/fit.h"
#include "chutelab/ptv/detection.h"
#include "chutelab/synth/camera.h"
#include "chutelab/synth/tracers.h"

namespace chutelab::ptv::testing {

struct Rig {
  std::vector<synth::PinholeCamera> truth;
  std::vector<std::unique_ptr<calibration::CameraModel>> models;
  std::vector<const calibration::CameraModel*> pointers() const {
    std::vector<const calibration::CameraModel*> p;
    for (const auto& m : models) p.push_back(m.get());
    return p;
  }
};

// Soloff 3-3-2 models fitted to the exact projections of a 9x9x5 grid filling [lo, hi].
inline std::unique_ptr<calibration::CameraModel> FitModel(const synth::PinholeCamera& camera,
                                                          const Eigen::Vector3d& lo,
                                                          const Eigen::Vector3d& hi) {
  std::vector<calibration::CalibrationPoint> points;
  for (int i = 0; i < 9; ++i) {
    for (int j = 0; j < 9; ++j) {
      for (int k = 0; k < 5; ++k) {
        const Eigen::Vector3d w(lo.x() + (hi.x() - lo.x()) * i / 8.0,
                                lo.y() + (hi.y() - lo.y()) * j / 8.0,
                                lo.z() + (hi.z() - lo.z()) * k / 4.0);
        points.push_back({camera.Project(w), w});
      }
    }
  }
  calibration::SoloffFitOptions options;
  options.robust.loss = calibration::RobustLoss::kNone;
  auto model = calibration::FitSoloff(points, camera.image_size, options);
  model->set_name(camera.name);
  return model;
}

// The synth rig looking down -Z at the box centre; models calibrated over the box grown by 2 mm.
inline Rig MakeRig(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, cv::Size size,
                   double distance_m = 0.3, double focal_px = 1700) {
  Rig rig;
  rig.truth = synth::MakeThreeCameraRig(0.5 * (lo + hi), distance_m, focal_px, size);
  const Eigen::Vector3d margin = Eigen::Vector3d::Constant(0.002);
  for (const auto& cam : rig.truth) rig.models.push_back(FitModel(cam, lo - margin, hi + margin));
  return rig;
}

}  // namespace chutelab::ptv::testing
