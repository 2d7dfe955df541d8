// The whole calibration of one camera, as `chutelab calibrate` runs it: read the inputs (points,
// plate images or a 3-D target image), detect and match dots, fit and select the model.
#pragma once

#include <string>
#include <vector>

#include "chutelab/calibration/calibrate.h"
#include "chutelab/calibration/dots.h"
#include "chutelab/calibration/grid.h"
#include "chutelab/core/config.h"
#include "chutelab/core/progress.h"

namespace chutelab::calibration {

enum class WorldUnit { kMetre, kMillimetre };
inline constexpr EnumNames<WorldUnit, 2> kWorldUnitNames{
    {{"m", WorldUnit::kMetre}, {"mm", WorldUnit::kMillimetre}}};
inline double MetresPer(WorldUnit unit) { return unit == WorldUnit::kMillimetre ? 1e-3 : 1.0; }

struct PlateImage {
  double z_m = 0;
  std::string path;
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
  std::vector<int> image_size = {0, 0};      // for --points: [width, height]; 0 = from the dots
  DotDetectionOptions detection;  // the plate file's polarity overrides detection.polarity
  GridMatchOptions grid;
  TargetMatchOptions target;
  bool IsValid(std::string* why) const;
};

struct PipelineResult {
  CalibrationResult calibration;
  std::vector<CalibrationPoint> points;  // what was fitted (metres)
  std::vector<std::string> log;          // one line per stage: dots detected, matched, ...
};

// Reads the `calibration` section of a config.
void ReadPipelineOptions(const ConfigNode& node, PipelineOptions* options);

// Reads `x y X Y Z` rows (world in `unit`) into calibration points (metres).
std::vector<CalibrationPoint> ReadCalibrationPoints(const std::string& path, WorldUnit unit);

PipelineResult RunCalibration(const PipelineInput& input, const PipelineOptions& options,
                              const ProgressCallback& progress = {});

}  // namespace chutelab::calibration
