// The streaming 3D-PTV job: frames of three cameras are read and detected in parallel chunk by
// chunk, matched into 3-D particles per frame, and linked into tracks, which go to a
// TrackWriter as they finish. Memory is bounded by the chunk size, whatever the sequence length.
#pragma once

#include <opencv2/core.hpp>

#include <cstdint>
#include <set>
#include <span>
#include <string>
#include <vector>

#include "chutelab/calibration/camera_model.h"
#include "chutelab/core/config.h"
#include "chutelab/core/image.h"
#include "chutelab/core/progress.h"
#include "chutelab/ptv/beads.h"
#include "chutelab/ptv/correspondence.h"
#include "chutelab/ptv/detection.h"
#include "chutelab/ptv/settings.h"
#include "chutelab/ptv/tracking.h"
#include "chutelab/ptv/tracks_io.h"

namespace chutelab::ptv {

struct BackgroundOptions {
  BackgroundMethod method = BackgroundMethod::kNone;
  int frames = 20;  // frames sampled evenly over the sequence for the per-pixel statistic
  bool IsValid(std::string* why) const;
};

// The paper's kind of recording (issue 29): colour frames in which every bead shows and the
// tracers differ from the bulk only by colour. Tracers are found by their outlines (beads.h) and
// each 3-D point is the centre of a sphere of `diameter_m` fitted to them in every camera that
// matched it; the grey detection, background and iterative reconstruction are not used.
struct BeadPtvOptions {
  bool enabled = false;
  double diameter_m = 3e-3;
  // The colours, RGB; unset (negative) ones are fitted to auto_sample_frames frames per camera.
  Eigen::Vector3d bulk_rgb = Eigen::Vector3d::Constant(-1);
  Eigen::Vector3d tracer_rgb = Eigen::Vector3d::Constant(-1);
  BayerPattern bayer = BayerPattern::kNone;  // frames stored as this camera's mosaic
  // The baseline blob-based trackers give, for comparison: the signal-weighted centroid of each
  // tracer's blob matched and triangulated as it is, no sphere fit.
  bool blob_centroids = false;
  // Pairs (tracers two cameras see) more than this many diameters below the bed surface that
  // the triplets around them give (BedSurface, cells of two diameters) are dropped as ghosts:
  // two layers of beads hide a tracer from every camera. 0 = keep them.
  double max_pair_depth_d = 2;
  BeadColourOptions colours;
  BeadDetectionOptions detection;
  bool IsValid(std::string* why) const;
};

struct PtvOptions {
  DetectionOptions detection;
  BeadPtvOptions beads;
  BackgroundOptions background;
  CorrespondenceOptions correspondence;
  TrackingOptions tracking;
  int chunk_frames = 32;  // frames per camera held in memory at once
  // Settings chosen from the data (settings.h): RunPtv measures a few sample frames and picks
  // the detection threshold and background level, the matching band, pairs and iterative
  // reconstruction, leaving alone the keys in `given`. Off for options built in code (their
  // fields are taken as set); ReadPtvOptions turns it on (config key `ptv.auto_settings`) and
  // fills `given` with the keys the configuration or --set wrote.
  bool auto_settings = false;
  int auto_sample_frames = 3;  // frames per camera measured for the choice
  std::set<std::string> given;
  bool IsValid(std::string* why) const;  // names the section: "tracking.dt_s = 0: ..."
};

// Reads every option from `node` (the `ptv` section), recording defaults.
void ReadPtvOptions(const ConfigNode& node, PtvOptions* options);

struct PtvCamera {
  std::string file;  // the camera file, for messages
  const calibration::CameraModel* model = nullptr;
  ImageSequence frames;
  // Frames in memory instead (the Python module): used when not empty, all of one size and
  // type; messages name them "<file> frame <k>".
  std::vector<cv::Mat> images;
  cv::Mat mask;  // CV_8UC1 ROI, empty = whole image
};

struct PtvSummary {
  std::int64_t frames = 0;
  std::array<std::int64_t, 3> particles_2d{0, 0, 0};
  std::int64_t particles_3d = 0;
  CorrespondenceStats correspondence;
  // With auto_settings: what was measured and what was chosen, and why.
  SceneMeasurement measured;
  std::vector<ChosenSetting> chosen;
  PtvOptions used;  // the options the run used, chosen settings applied
  TrackingSummary tracking;
  std::string bead_colours;  // bead mode: the colours used (BeadColours::Describe)
  // bead mode: pairs dropped by max_pair_depth_d, or behind a bead where the bed is not known
  std::int64_t pairs_below_surface = 0;
  double read_detect_s = 0, match_s = 0, track_s = 0, total_s = 0;
  std::vector<std::string> warnings;  // what the run found implausible (each one line)
  std::string BriefReport() const;
};

// Throws InputError for mismatched frame counts (naming the camera and the frame), a frame whose
// size differs from its camera model, a corrupt frame (naming it), or an invalid option.
PtvSummary RunPtv(std::span<const PtvCamera> cameras, const PtvOptions& options, TrackSink* writer,
                  const ProgressCallback& progress = {});

}  // namespace chutelab::ptv
