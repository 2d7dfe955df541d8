// Writes a small three-camera PTV sample to a folder: cam1.yaml..cam3.yaml (Soloff models fitted
// to the true synth cameras) and cam1/00000.tif.. frames of the analytic chute stream, with the
// truth returned.
#pragma once

#include <filesystem>
#include <string>

#include "chutelab/calibration/camera_model.h"
#include "chutelab/core/image.h"
#include "ptv_test_util.h"

namespace chutelab::ptv::testing {

struct Sample {
  std::string dir;
  std::vector<synth::TruthTrack> truth;
  Rig rig;
};

inline const Eigen::Vector3d kSampleLo(-0.018, -0.018, -0.008), kSampleHi(0.018, 0.018, 0.008);

// `blank_frames`: frames [first, last] rendered without tracers (an empty-frame hard case).
inline Sample WriteSample(const std::string& dir, int frames, int tracers,
                          std::pair<int, int> blank_frames = {-1, -1}) {
  namespace fs = std::filesystem;
  fs::remove_all(dir);
  fs::create_directories(dir);
  Sample s;
  s.dir = dir;
  s.rig = MakeRig(kSampleLo, kSampleHi, cv::Size(256, 256));
  synth::TracerSetOptions set;
  set.box_min = kSampleLo;
  set.box_max = kSampleHi;
  set.tracers = tracers;
  set.frames = frames;
  set.seed = 5;
  // The chute stream, shifted down by 27 mm so its flowing layer fills the rig's box.
  synth::ChuteStreamOptions flow;
  flow.radius_m = 0.05;
  flow.surface_height_m = 0.045;
  flow.surface_slope = 0;
  flow.surface_amplitude_m = 0;
  flow.drift_m_s = 0.1;
  synth::TracerSetOptions shifted = set;
  // The chute frame box that maps onto the rig box by (x, y, z) -> (x, y - 0.027, z).
  shifted.box_min = kSampleLo + Eigen::Vector3d(0, 0.027, 0);
  shifted.box_max = kSampleHi + Eigen::Vector3d(0, 0.027, 0);
  s.truth = synth::GenerateChuteTracers(flow, shifted);
  for (auto& t : s.truth) {
    for (auto& p : t.positions) p.y() -= 0.027;
  }
  synth::TracerImageOptions look;
  look.sigma_px = 0.55;
  WriteRecording(dir, s.rig.truth, s.rig.models, s.truth, look, frames, blank_frames);
  return s;
}

}  // namespace chutelab::ptv::testing
