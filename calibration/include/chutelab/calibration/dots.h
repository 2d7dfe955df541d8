// Dot detection on calibration-plate images: background normalisation (uneven illumination,
// vignetting), thresholding, size and shape checks (dust, reflections, dots cut by the border
// are dropped), and sub-pixel centres.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <string>
#include <vector>

#include "chutelab/core/config.h"

namespace chutelab::calibration {

// Dark dots on a bright plate, or the reverse; kAuto: found from the image (DetectPolarity), or
// from the start points of a 3-D target.
enum class DotPolarity { kDark, kBright, kAuto };
inline constexpr EnumNames<DotPolarity, 3> kDotPolarityNames{
    {{"dark", DotPolarity::kDark}, {"bright", DotPolarity::kBright}, {"auto", DotPolarity::kAuto}}};

// Sub-pixel centre estimators. kCentroid: intensity-weighted centroid of the normalised
// contrast over the dilated blob. kGaussian: least-squares fit of an elliptical Gaussian plus
// background (Ceres). Measured accuracy: docs/formats.md and bench/calibration.
enum class DotCentre { kCentroid, kGaussian };
inline constexpr EnumNames<DotCentre, 2> kDotCentreNames{
    {{"centroid", DotCentre::kCentroid}, {"gaussian", DotCentre::kGaussian}}};

struct DotDetectionOptions {
  DotPolarity polarity = DotPolarity::kDark;
  DotCentre centre = DotCentre::kGaussian;  // measured: more accurate, see bench
  double min_diameter_px = 3;               // equivalent-circle diameter limits
  double max_diameter_px = 120;
  double max_aspect_ratio = 3;  // major / minor axis (oblique views make ellipses)
  double min_fill = 0.75;       // area / area of the moment ellipse; dust and streaks fail
  double max_fill = 1.25;
  // Blobs smaller or larger than these fractions of the median blob diameter are dust or
  // reflections (marker dots are up to ~2.5x larger than the others).
  double min_relative_diameter = 0.7;
  double max_relative_diameter = 3.0;
  // Blob vs its moment ellipse: (pixels in one but not the other) / area; irregular dust fails.
  double max_shape_mismatch = 0.25;
  int border_margin_px = 2;  // blobs this close to the border are dropped (cut dots)
  double threshold = 0;      // on the normalised contrast (0..1); 0 = Otsu
  bool IsValid(std::string* why) const;
};

struct Dot {
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();  // px
  double diameter_px = 0;  // equivalent-circle diameter of the thresholded blob
  double aspect_ratio = 1;
  double contrast = 0;  // peak normalised contrast
};

struct DotDetectionSummary {
  int blobs = 0;  // connected components above threshold
  int dropped_border = 0;
  int dropped_size = 0;
  int dropped_shape = 0;
  int dropped_relative_size = 0;
  double threshold = 0;
};

// Which way the dots go, from the image alone: the sign of the heavier tail of the local
// contrast (sparse dots make one tail long). `image`: CV_8UC1 or CV_16UC1.
DotPolarity DetectPolarity(const cv::Mat& image);

// `image`: CV_8UC1 or CV_16UC1 (InputError otherwise). polarity kAuto: DetectPolarity.
std::vector<Dot> DetectDots(const cv::Mat& image, const DotDetectionOptions& options,
                            DotDetectionSummary* summary = nullptr);

void ReadDotDetectionOptions(const ConfigNode& node, DotDetectionOptions* options);

}  // namespace chutelab::calibration
