// Settings chosen from the data (issue 14): what a recording needs is measured on a few sample
// frames (background level and noise, seeding density, share of clipped peaks, the epipolar
// ambiguity and triplet residuals of a wide-band probe matching, the cameras' calibration
// residuals), and the detection threshold, matching band, pairs and iterative reconstruction
// are picked from those figures. Keys the user gave are never changed. Each choice carries its
// reason, for the log.
//
//   SceneMeasurement m = MeasureLevels(frames_of_one_camera...);     // images
//   std::vector<ChosenSetting> log = ChooseDetection(m, given, &options.detection);
//   MeasureMatching(cameras, detected_sample, &m);                    // particles
//   ChooseMatching(m, given, &options.correspondence, &log);
#pragma once

#include <opencv2/core.hpp>

#include <array>
#include <set>
#include <span>
#include <string>
#include <vector>

#include "chutelab/calibration/camera_model.h"
#include "chutelab/ptv/correspondence.h"
#include "chutelab/ptv/detection.h"

namespace chutelab::ptv {

struct SceneMeasurement {
  // Images (MeasureLevels): counts, image units.
  double background_counts = -1;  // median pixel; -1 = not measured
  double noise_counts = 0;        // from the dark side of the pixel histogram (median - 15.9 %)
  // Detections (MeasureDetections).
  int frames = 0;  // sample frames per camera
  double ppp = 0;  // detected particles per pixel, mean over cameras and frames
  // The density a particle sees around it (where the particles are, not over the whole frame):
  // per 32 x 32 px tile, sum n (n - 1) / (tile area x sum n), unbiased for a Poisson seeding.
  double local_ppp = 0;
  // Particles expected to have another image within 2 px in at least one of the three cameras
  // at that density (Poisson): 1 - exp(-3 pi 2^2 local_ppp).
  double overlap_share = 0;
  double clipped_share = 0;       // detected peaks that are clipped
  double median_peak_counts = 0;  // of the detected peaks
  // Probe matching (MeasureMatching): a wide band, triplets only.
  double probe_band_px = 2.0;
  double band_candidates = 0;  // mean camera-2 candidates in a camera-1 particle's band
  double triplets_per_particle = 0;
  double residual_median_px = -1;  // RMS triplet residual, median; -1 = no triplet
  double calibration_rms_px = 0;   // largest fit RMS of the camera models
  // False candidates per band and per px of band half-width (the band's ambiguity).
  double FalseCandidatesPerPx() const;
  std::string BriefReport() const;
};

struct ChosenSetting {
  std::string key;  // "correspondence.tolerance_px"
  std::string value;
  std::string why;
};

// Median and noise of one frame (8- or 16-bit), on the background side of the polarity.
void MeasureLevels(std::span<const cv::Mat> frames, Polarity polarity, SceneMeasurement* m);
// Density, clipped share and median peak of detections in frames of `size`.
void MeasureDetections(std::span<const std::array<std::vector<Particle2D>, 3>> detected,
                       cv::Size size, SceneMeasurement* m);
// Probe matching of the sample with a wide band: ambiguity and residuals; calibration RMS.
void MeasureMatching(std::span<const calibration::CameraModel* const> cameras,
                     std::span<const std::array<std::vector<Particle2D>, 3>> detected,
                     SceneMeasurement* m);

// Background level and threshold (when the background is not removed by images).
// `given` holds the keys the user set ("detection.threshold"); they are left alone.
std::vector<ChosenSetting> ChooseDetection(const SceneMeasurement& m,
                                           const std::set<std::string>& given,
                                           bool background_images, DetectionOptions* options);
// Band, residual, pairs and iterative reconstruction; appends to `log`.
void ChooseMatching(const SceneMeasurement& m, const std::set<std::string>& given,
                    CorrespondenceOptions* options, std::vector<ChosenSetting>* log);

}  // namespace chutelab::ptv
