// Finding a 3-D target's dots in its photograph, guided by the camera model: the dots are looked
// for only where the current model expects one, on a background-normalised contrast map, and
// the search grows outward over the target from the hand-picked start points, the model refitted
// as dots are accepted. Every target dot that is not accepted keeps the rule that refused it.
//
//   TargetImageOptions options;                 // polarity auto, SNR >= 4, window 0.3 pitch
//   TargetImageSummary summary;
//   auto points = DetectTargetDots(image, target, start, options, &summary);
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <string>
#include <vector>

#include "chutelab/calibration/dots.h"
#include "chutelab/calibration/fit.h"
#include "chutelab/core/config.h"

namespace chutelab::calibration {

struct TargetImageOptions {
  DotPolarity polarity = DotPolarity::kAuto;  // auto: from the image at the start points
  // A dot is accepted where the matched-filter contrast (dot-sized disc minus its surrounding
  // ring) is at least this many noise standard deviations.
  double min_snr = 4.0;
  // Search window radius around the model's prediction, as a fraction of the local projected
  // dot pitch (the distance to the nearest target dot, in px).
  double search_radius = 0.3;
  // Dot size range, relative to the median diameter of the dots at the start points.
  double min_relative_diameter = 0.4;
  double max_relative_diameter = 2.5;
  double max_aspect_ratio = 3;
  // After the last fit, accepted dots farther from the matching model than max(residual_sigma *
  // sigma, max_residual_pitch * local pitch) were taken from the wrong place and are refused
  // (dots a little off stay: the calibration's robust fit judges those, and reports them).
  double residual_sigma = 5;
  double max_residual_pitch = 0.15;
  int border_margin_px = 2;  // dots whose window touches the border are refused (cut dots)
  bool IsValid(std::string* why) const;
  // Reads the `calibration.target` keys (docs/cli.md) over these values, then checks them
  // (InputError naming the file).
  void Read(const ConfigNode& node);
};

// A target dot not accepted, and why.
struct TargetDotRejection {
  int target_index = 0;
  Eigen::Vector3d world = Eigen::Vector3d::Zero();      // metres
  Eigen::Vector2d predicted = Eigen::Vector2d::Zero();  // px, by the final matching model
  double snr = 0;                                       // best contrast found in the window
  double residual_px = -1;  // distance of the dot found from the prediction (-1: none found)
  std::string rule;         // "outside the image", "no dot above SNR 4", "size", ...
};

struct TargetImageSummary {
  DotPolarity polarity = DotPolarity::kBright;  // the one used
  bool polarity_found = false;                  // found from the image (auto)
  double start_diameter_px = 0;                 // median dot diameter at the start points
  double noise = 0;                             // median noise standard deviation (counts)
  int target_dots = 0;
  int start_points = 0;
  int accepted = 0;
  int rounds = 0;
  double rms_px = 0;  // of the accepted dots about the final matching model
  std::string model;  // the final matching model
  std::vector<TargetDotRejection> rejected;
  std::string BriefReport() const;  // one line: accepted, refused per rule
};

// `image`: CV_8UC1 or CV_16UC1. `target`: every dot's world position (metres); `start`: >= 4
// hand-picked correspondences (metres; pixels may be rough, a few px). Returns one calibration
// point per accepted target dot, in target order. InputError if the start points do not lie on
// target dots, the polarity set disagrees with the image, or too few start dots are found.
std::vector<CalibrationPoint> DetectTargetDots(const cv::Mat& image,
                                               const std::vector<Eigen::Vector3d>& target,
                                               const std::vector<CalibrationPoint>& start,
                                               const TargetImageOptions& options,
                                               TargetImageSummary* summary = nullptr);

}  // namespace chutelab::calibration
