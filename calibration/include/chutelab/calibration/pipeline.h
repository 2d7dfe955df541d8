// The whole calibration of one camera, as `chutelab calibrate` runs it: read the inputs (points,
// plate images or a 3-D target image), detect and match dots, fit and select the model.
#pragma once

#include <span>
#include <string>
#include <vector>

#include "chutelab/calibration/calibrate.h"
#include "chutelab/calibration/dots.h"
#include "chutelab/calibration/grid.h"
#include "chutelab/calibration/target.h"
#include "chutelab/core/config.h"
#include "chutelab/core/progress.h"

namespace chutelab::calibration {

enum class WorldUnit { kMetre, kMillimetre };
inline constexpr EnumNames<WorldUnit, 2> kWorldUnitNames{
    {{"m", WorldUnit::kMetre}, {"mm", WorldUnit::kMillimetre}}};
inline double MetresPer(WorldUnit unit) { return unit == WorldUnit::kMillimetre ? 1e-3 : 1.0; }

struct PlateImage {
  double z_m = 0;
  std::string path;  // read unless `image` is given; names the image in messages
  cv::Mat image;     // in memory instead (the Python module)
};

// Exactly one of: points_path; plate_path + plate_images; target_path + target_image +
// start_path.
struct PipelineInput {
  std::string points_path;
  std::string plate_path;
  std::vector<PlateImage> plate_images;
  std::string target_path, target_image, start_path;
};

struct PipelineOptions {
  CalibrateOptions calibrate;
  WorldUnit world_unit = WorldUnit::kMetre;  // of point, target and start files
  // For --points: [width, height]; 0 = unknown (the camera file then claims no size).
  std::vector<int> image_size = {0, 0};
  // The plate file's polarity overrides detection.polarity; auto: found from the image (the
  // start points, for a target).
  DotDetectionOptions detection = [] {
    DotDetectionOptions d;
    d.polarity = DotPolarity::kAuto;
    return d;
  }();
  GridMatchOptions grid;
  TargetMatchOptions target;        // MatchTarget (detected dots); kept for the API
  TargetImageOptions target_image;  // the `target` keys of DetectTargetDots
  bool IsValid(std::string* why) const;
};

struct PipelineResult {
  CalibrationResult calibration;
  std::vector<CalibrationPoint> points;  // what was fitted (metres)
  std::vector<std::string> log;          // one line per stage: dots detected, matched, ...
  std::vector<TargetDotRejection> target_rejected;  // --target: target dots not found, and why
};

// Stops (InputError naming `what` and the setting to change) if dots `spacing_m` apart in
// `unit` are implausible for a lab target: more than 10 cm apart read as metres (the file is
// probably in mm), or less than 20 um apart read as millimetres (probably metres).
void CheckWorldUnit(double spacing_m, WorldUnit unit, const std::string& what);
// Median distance from each world position to its nearest distinct neighbour (metres).
double MedianDotSpacing(std::span<const Eigen::Vector3d> world);

// Reads the `calibration` section of a config.
void ReadPipelineOptions(const ConfigNode& node, PipelineOptions* options);

// Reads `x y X Y Z` rows (world in `unit`) into calibration points (metres).
std::vector<CalibrationPoint> ReadCalibrationPoints(const std::string& path, WorldUnit unit);

PipelineResult RunCalibration(const PipelineInput& input, const PipelineOptions& options,
                              const ProgressCallback& progress = {});

}  // namespace chutelab::calibration
