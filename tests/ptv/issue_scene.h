// The recording of issue 14, made by synth: three pinhole cameras with Brown distortion
// (1024 x 768 px), pinhole models fitted exactly to projected points of a 3-D grid, tracers in a
// 40 x 36 x 26 mm box moving with shear and a sideways drift, pixel-integrated Gaussian images of
// e^-2 diameter 3 px, background 10 counts, noise 2 counts, 8-bit. `peak` 210 counts (none
// clipped) or 510 (every true peak about 2x full scale, clipped). Written as TIFF frames and
// camera files for RunPtv / `chutelab ptv`; shared by tests/ptv and bench/ptv.
#pragma once

#include <Eigen/Core>

#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "chutelab/calibration/pinhole_fit.h"
#include "chutelab/core/image.h"
#include "chutelab/synth/camera.h"
#include "chutelab/synth/tracers.h"
#include "ptv_test_util.h"

namespace chutelab::ptv::testing {

struct IssueScene {
  std::string dir;
  std::vector<synth::PinholeCamera> truth;
  std::vector<std::unique_ptr<calibration::CameraModel>> models;
  std::vector<synth::TruthTrack> tracks;
  Eigen::Vector3d lo, hi;  // the box (m)
};

struct IssueSceneOptions {
  cv::Size size{1024, 768};
  int tracers = 800;  // about 0.001 ppp at 1024 x 768
  int frames = 30;
  double peak = 210;
  double drift_m_s = 0.2;
  std::uint64_t seed = 3;
  // Focal length at 1024 px wide: 5200 fills most of the frame with the box (issue 14); 2600
  // confines it to about 350 x 310 px, eight times denser there (issue 35).
  double focal_px = 5200;
  bool keep_files = false;  // RunDefaults leaves the frames and cameras for a command to time
};

inline IssueScene WriteIssueScene(const std::string& dir, const IssueSceneOptions& o) {
  namespace fs = std::filesystem;
  fs::remove_all(dir);
  fs::create_directories(dir);
  IssueScene s;
  s.dir = dir;
  // Box in the chute frame: x across (40 mm), y up (36 mm, above the bottom of a 50 mm radius
  // chute at |x| = 20 mm), z along the stream (26 mm).
  s.lo = Eigen::Vector3d(-0.020, 0.005, -0.013);
  s.hi = Eigen::Vector3d(0.020, 0.041, 0.013);
  const Eigen::Vector3d centre = 0.5 * (s.lo + s.hi);
  // Cameras look down -Z at the box (the stream comes towards them, sheared in y, drifting in x).
  s.truth = synth::MakeThreeCameraRig(centre, 0.3, o.focal_px * o.size.width / 1024.0, o.size);
  const double k1[3] = {-0.12, 0.08, -0.05}, k2[3] = {0.05, -0.03, 0.02};
  const double p1[3] = {4e-4, -3e-4, 2e-4}, p2[3] = {-2e-4, 3e-4, 5e-4};
  for (int c = 0; c < 3; ++c) {
    s.truth[c].k1 = k1[c];
    s.truth[c].k2 = k2[c];
    s.truth[c].p1 = p1[c];
    s.truth[c].p2 = p2[c];
    // Exact calibration: projected points of a 3-D grid over the box grown by 2 mm.
    const Eigen::Vector3d a = s.lo - Eigen::Vector3d::Constant(0.002);
    const Eigen::Vector3d b = s.hi + Eigen::Vector3d::Constant(0.002);
    const std::vector<calibration::CalibrationPoint> points = GridPoints(s.truth[c], a, b);
    calibration::PinholeFitOptions fit;
    fit.robust.loss = calibration::RobustLoss::kNone;
    auto model = calibration::FitPinhole(points, o.size, fit);
    model->set_name(s.truth[c].name);
    model->set_volume({a, b});
    s.models.push_back(std::move(model));
  }
  synth::TracerSetOptions set;
  set.box_min = s.lo;
  set.box_max = s.hi;
  set.tracers = o.tracers;
  set.frames = o.frames;
  set.seed = o.seed;
  synth::ChuteStreamOptions flow;
  flow.radius_m = 0.05;
  flow.surface_height_m = 0.045;
  flow.surface_slope = 0;
  flow.surface_amplitude_m = 0;
  flow.surface_speed_m_s = 1.0;
  flow.drift_m_s = o.drift_m_s;
  s.tracks = synth::GenerateChuteTracers(flow, set);
  synth::TracerImageOptions look;
  look.sigma_px = 0.75;
  look.peak = o.peak;
  look.background = 10;
  look.noise_std = 2;
  WriteRecording(dir, s.truth, s.models, s.tracks, look, o.frames);
  return s;
}

}  // namespace chutelab::ptv::testing
