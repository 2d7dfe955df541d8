// 2-D particle detection in one camera frame: optional background removal, threshold plus local
// maxima (so touching particle images split into one particle per peak), sub-pixel centres,
// size and intensity per particle, and a region-of-interest mask.
//
//   DetectionOptions options;              // bright particles, gaussian sub-pixel fit
//   cv::Mat background = EstimateBackground(first_frames, BackgroundMethod::kMedian);
//   std::vector<Particle2D> found = DetectParticles(frame, options, background, roi);
#pragma once

#include <opencv2/core.hpp>

#include <string>
#include <vector>

#include "chutelab/core/config.h"

namespace chutelab::ptv {

enum class Polarity { kBright, kDark };
inline constexpr EnumNames<Polarity, 2> kPolarityNames{
    {{"bright", Polarity::kBright}, {"dark", Polarity::kDark}}};

// Sub-pixel centre estimators. bench/ptv measures their error (RESULTS.md); the three-point
// Gaussian fit is the default because it has the smallest error for 2-4 px particle images.
enum class Subpixel { kGaussian3, kCentroid3, kCentroid5 };
inline constexpr EnumNames<Subpixel, 3> kSubpixelNames{{{"gaussian", Subpixel::kGaussian3},
                                                        {"centroid3", Subpixel::kCentroid3},
                                                        {"centroid5", Subpixel::kCentroid5}}};

// Centre estimator for a blob whose peak is clipped (saturated): a 3-point fit on a flat top puts
// the centre on the brightest pixel. kFlankFit fits a pixel-integrated Gaussian (centre,
// amplitude, radius per axis) to the unclipped pixels of the 5x5 window; kBlobCentroid takes the
// signal-weighted centroid of the window; kSame keeps `subpixel`. tests/ptv/detection_test.cpp
// measures them against the noise-propagated bound.
enum class ClippedSubpixel { kFlankFit, kBlobCentroid, kSame };
inline constexpr EnumNames<ClippedSubpixel, 3> kClippedSubpixelNames{
    {{"flank_fit", ClippedSubpixel::kFlankFit},
     {"centroid", ClippedSubpixel::kBlobCentroid},
     {"same", ClippedSubpixel::kSame}}};

enum class BackgroundMethod { kNone, kMinimum, kMedian };
inline constexpr EnumNames<BackgroundMethod, 3> kBackgroundMethodNames{
    {{"none", BackgroundMethod::kNone},
     {"minimum", BackgroundMethod::kMinimum},
     {"median", BackgroundMethod::kMedian}}};

struct DetectionOptions {
  Polarity polarity = Polarity::kBright;
  // A peak must exceed the background by more than this (image counts, 8- or 16-bit scale).
  double threshold = 25;
  // Pixels above threshold within the 5x5 window of a peak; rejects hot pixels and blobs.
  int min_area_px = 2;
  int max_area_px = 25;
  Subpixel subpixel = Subpixel::kGaussian3;
  ClippedSubpixel clipped_subpixel = ClippedSubpixel::kFlankFit;
  // Raw counts at which the sensor clips (bright particles: a peak pixel at or above it is
  // clipped; dark particles clip at 0). 0 = the full scale of the image type (255 or 65535).
  double saturation_level = 0;
  // Peaks on the outermost pixel ring have a one-sided neighbourhood, so a biased centre: drop.
  bool reject_border_peaks = true;
  // Constant background (counts) subtracted when no background image is given.
  double background_level = 0;
  // Touching images: peaks closer than this (px) are fitted jointly, a sum of pixel-integrated
  // Gaussians (one centre and amplitude each, one shared radius per axis) fitted to the
  // unclipped pixels around all of them, so a neighbour's flank does not pull a centre
  // (groups of up to 4; larger groups keep their single-image centres). 0 = off.
  double joint_fit_px = 4.5;
  // Merged images: a blob with one maximum that is elongated and carries about twice the light
  // of the frame's typical blob is fitted as two images and split (motion-blur streaks carry the
  // light of one image and stay whole). detection.cpp gives the criteria.
  bool split_merged = true;

  bool IsValid(std::string* why) const;
};

struct Particle2D {
  float x = 0;           // px, image coordinates (origin at the centre of the top-left pixel)
  float y = 0;           // px
  float peak = 0;        // counts above background at the peak pixel
  float intensity = 0;   // summed counts above background in the 3x3 neighbourhood
  int area_px = 0;       // pixels above threshold in the 5x5 window
  bool clipped = false;  // the peak pixel is saturated; centre from `clipped_subpixel`
  bool split = false;    // one of two images split from a merged blob (`split_merged`)
};

// Detects particles in a CV_8UC1, CV_16UC1 or finite CV_32FC1 image. `background` (same size and
// type) is subtracted if not empty; `mask` (CV_8UC1, same size) keeps peaks where it is non-zero.
// Throws InputError for a wrong type or size. Results are in raster order of their peaks (the
// second image split from a merged blob follows the first).
std::vector<Particle2D> DetectParticles(const cv::Mat& image, const DetectionOptions& options,
                                        const cv::Mat& background = {}, const cv::Mat& mask = {});
// As above, reusing `found` (cleared first).
void DetectParticles(const cv::Mat& image, const DetectionOptions& options,
                     const cv::Mat& background, const cv::Mat& mask,
                     std::vector<Particle2D>* found);

// Counts above background (with the polarity's sign, never negative) at the pixel nearest to
// (x, y); 0 outside the image.
float SignalAt(const cv::Mat& image, const cv::Mat& background, const DetectionOptions& options,
               double x, double y);

// Whether the pixel at (x, y) of a CV_8UC1 or CV_16UC1 frame is clipped: at the saturation level
// (or full scale) for bright particles, at 0 for dark ones. False outside the image.
bool IsClipped(const cv::Mat& image, const DetectionOptions& options, int x, int y);

// Per-pixel minimum (bright particles) / maximum (dark particles) or median over `frames`, all of
// the same size and type; the result has their type. kNone returns an empty Mat.
cv::Mat EstimateBackground(const std::vector<cv::Mat>& frames, BackgroundMethod method,
                           Polarity polarity = Polarity::kBright);

}  // namespace chutelab::ptv
