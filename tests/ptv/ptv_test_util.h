// Shared fixtures for the PTV tests: a three-camera rig (true synth cameras plus Soloff models
// fitted to exact projections of a 3-D grid), and recordings written for RunPtv (camera files and
// rendered tracer frames; ptv_sample.h and issue_scene.h build on them).
#pragma once

#include <Eigen/Core>

#include <cstdio>
#include <filesystem>
#include <memory>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "chutelab/calibration/camera_model.h"
#include "chutelab/calibration/fit.h"
#include "chutelab/core/image.h"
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

// Exact projections of a 9x9x5 grid filling [lo, hi]: calibration points for fitted models.
inline std::vector<calibration::CalibrationPoint> GridPoints(const synth::PinholeCamera& camera,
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
  return points;
}

// Soloff 3-3-2 models fitted to the exact projections of a 9x9x5 grid filling [lo, hi].
inline std::unique_ptr<calibration::CameraModel> FitModel(const synth::PinholeCamera& camera,
                                                          const Eigen::Vector3d& lo,
                                                          const Eigen::Vector3d& hi) {
  calibration::SoloffFitOptions options;
  options.robust.loss = calibration::RobustLoss::kNone;
  auto model = calibration::FitSoloff(GridPoints(camera, lo, hi), camera.image_size, options);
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

// Writes a recording for RunPtv / `chutelab ptv` into `dir`: cam1.yaml..cam3.yaml (`models`)
// and cam1/00000.tif.. frames of `tracks` seen by the true `cameras` with `look`. Frames in
// [blank.first, blank.second] are rendered without tracers (an empty-frame hard case).
inline void WriteRecording(const std::string& dir, std::span<const synth::PinholeCamera> cameras,
                           std::span<const std::unique_ptr<calibration::CameraModel>> models,
                           const std::vector<synth::TruthTrack>& tracks,
                           const synth::TracerImageOptions& look, int frames,
                           std::pair<int, int> blank = {-1, -1}) {
  for (std::size_t c = 0; c < cameras.size(); ++c) {
    SaveCameraModel(*models[c], dir + "/cam" + std::to_string(c + 1) + ".yaml");
    std::filesystem::create_directories(dir + "/cam" + std::to_string(c + 1));
  }
  for (int f = 0; f < frames; ++f) {
    synth::FrameTruth now = synth::TruthAtFrame(tracks, f);
    if (f >= blank.first && f <= blank.second) now = {};
    for (std::size_t c = 0; c < cameras.size(); ++c) {
      const auto r = synth::RenderTracerFrame(cameras[c], now.positions, now.ids, look, f);
      char name[64];
      std::snprintf(name, sizeof(name), "/cam%d/%05d.tif", static_cast<int>(c + 1), f);
      WriteImage(dir + name, r.image);
    }
  }
}

}  // namespace chutelab::ptv::testing
