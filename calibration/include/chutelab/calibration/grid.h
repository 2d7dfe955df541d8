// Assigning detected dots their world positions: a dot plate described in YAML (rows, cols,
// pitch, reference dot, marker dots), or a 3-D target (all dot positions) matched by
// projecting it with a model started from hand-picked correspondences.
#pragma once

#include <Eigen/Core>

#include <string>
#include <vector>

#include "chutelab/calibration/dots.h"
#include "chutelab/calibration/fit.h"

namespace chutelab::calibration {

struct PlateMarker {
  int row = 0, col = 0;
  double diameter_m = 0;
};

// World position of dot (row, col): reference_world + pitch ((col - reference_col) X +
// (row - reference_row) Y); the plate height Z comes with each image.
struct PlateDescription {
  int rows = 0, cols = 0;
  double pitch_m = 0;
  double dot_diameter_m = 0;
  DotPolarity polarity = DotPolarity::kDark;
  int reference_row = 0, reference_col = 0;
  Eigen::Vector2d reference_world = Eigen::Vector2d::Zero();  // X, Y (metres)
  std::vector<PlateMarker> markers;  // one or two, larger than the other dots
  // The camera looks at the plate from +Z (the side Z increases towards), so the image of
  // the plate's X-Y axes is mirrored (image y points down). Set false for a camera below.
  bool viewed_from_positive_z = true;
  Eigen::Vector2d World(int row, int col) const;
  bool IsValid(std::string* why) const;
};

// Reads a plate file (docs/formats.md); InputError names the file and key.
PlateDescription LoadPlateDescription(const std::string& yaml_path);

struct GridMatchOptions {
  double match_tolerance = 0.3;    // fraction of the local dot spacing
  double marker_size_ratio = 1.3;  // markers: diameter above this times the median dot's
  bool IsValid(std::string* why) const;
};

struct GridMatch {
  int row = 0, col = 0;
  int dot = 0;  // index into the detected dots
};

struct GridMatchSummary {
  int detected = 0;
  int matched = 0;
  int markers_found = 0;
  int unmatched = 0;  // detections left over (spurious blobs)
  // Several lattice orientations (e.g. 180 degrees apart, for a symmetric marker pair with the
  // plate's edges out of view) fitted equally well; the one with columns nearest image +x won.
  bool orientation_by_convention = false;
};

// Throws InputError if the markers cannot be found or the lattice cannot be followed.
std::vector<GridMatch> MatchPlateGrid(const std::vector<Dot>& dots, const PlateDescription& plate,
                                      const GridMatchOptions& options,
                                      GridMatchSummary* summary = nullptr);

struct TargetMatchOptions {
  double match_tolerance_px = 0;  // 0: 0.3 of the median nearest-neighbour dot spacing
  int iterations = 6;
  bool IsValid(std::string* why) const;
};

struct TargetMatchSummary {
  int target_dots = 0;
  int detected = 0;
  int start_points = 0;
  int matched = 0;
  double rms_px = 0;  // of the final matching model
};

// Matches a 3-D target (world positions) to detected dots, starting from >= 4 hand-picked
// correspondences: an affine camera from the start points, then pinhole models refitted as
// matches accumulate. Returns the matched calibration points.
std::vector<CalibrationPoint> MatchTarget(const std::vector<Dot>& dots,
                                          const std::vector<Eigen::Vector3d>& target,
                                          const std::vector<CalibrationPoint>& start,
                                          cv::Size image_size, const TargetMatchOptions& options,
                                          TargetMatchSummary* summary = nullptr);

}  // namespace chutelab::calibration
