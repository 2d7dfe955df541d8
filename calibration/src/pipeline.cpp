// `chutelab calibrate` as a library call: inputs -> dots -> matches -> model.
#include "chutelab/calibration/pipeline.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <exception>
#include <map>
#include <utility>
#include <vector>

#include "chutelab/core/error.h"
#include "chutelab/core/image.h"
#include "chutelab/core/text_table.h"

namespace chutelab::calibration {

bool PipelineOptions::IsValid(std::string* why) const {
  if (!calibrate.IsValid(why) || !detection.IsValid(why) || !grid.IsValid(why) ||
      !target.IsValid(why) || !target_image.IsValid(why)) {
    return false;
  }
  if (image_size.size() != 2 || image_size[0] < 0 || image_size[1] < 0) {
    if (why) *why = "calibration.image_size: must be [width, height] (0 = unknown)";
    return false;
  }
  return true;
}

void ReadPipelineOptions(const ConfigNode& node, PipelineOptions* options) {
  ReadCalibrateOptions(node, &options->calibrate);
  node.GetEnum("world_unit", &options->world_unit, kWorldUnitNames);
  node.Get("image_size", &options->image_size);
  ReadDotDetectionOptions(node.Child("detection"), &options->detection);
  const ConfigNode grid = node.Child("grid");
  grid.Get("match_tolerance", &options->grid.match_tolerance);
  grid.Get("marker_size_ratio", &options->grid.marker_size_ratio);
  const ConfigNode target = node.Child("target");
  target.Get("match_tolerance_px", &options->target.match_tolerance_px);
  target.Get("iterations", &options->target.iterations);
  options->target_image.Read(target);
  std::string why;
  if (!options->IsValid(&why)) throw InputError(node.SourceFor(why) + ": " + why);
}

std::vector<CalibrationPoint> ReadCalibrationPoints(const std::string& path, WorldUnit unit) {
  const NumericTable table = ReadNumericTable(path, 5);
  if (!table.rows.empty() && table.rows[0].size() != 5) {
    throw InputError(
        fmt::format("{}: expected 5 columns 'x y X Y Z', got {}", path, table.rows[0].size()));
  }
  std::vector<CalibrationPoint> points;
  for (const auto& row : table.rows) {
    // Rows with a pixel outside the image (MyPTV writes -1 -1 for a dot not found) are skipped.
    if (row[0] < -0.5 || row[1] < -0.5) continue;
    points.push_back({{row[0], row[1]}, MetresPer(unit) * Eigen::Vector3d(row[2], row[3], row[4])});
  }
  if (points.empty()) throw InputError(path + ": no calibration points");
  return points;
}

double MedianDotSpacing(std::span<const Eigen::Vector3d> world) {
  std::vector<double> nearest;
  for (std::size_t i = 0; i < world.size(); ++i) {
    double d = 1e300;
    for (std::size_t j = 0; j < world.size(); ++j) {
      const double e = (world[i] - world[j]).norm();
      if (e > 0) d = std::min(d, e);
    }
    if (d < 1e300) nearest.push_back(d);
  }
  if (nearest.empty()) return 0;
  auto middle = nearest.begin() + nearest.size() / 2;
  std::nth_element(nearest.begin(), middle, nearest.end());
  return *middle;
}

void CheckWorldUnit(double spacing_m, WorldUnit unit, const std::string& what) {
  if (unit == WorldUnit::kMetre && spacing_m > 0.1) {
    throw InputError(fmt::format(
        "{}: neighbouring dots are {:g} m apart with calibration.world_unit = m; if the file is "
        "in millimetres, set calibration.world_unit=mm (--set calibration.world_unit=mm)",
        what, spacing_m));
  }
  if (unit == WorldUnit::kMillimetre && spacing_m > 0 && spacing_m < 2e-5) {
    throw InputError(fmt::format(
        "{}: neighbouring dots are {:g} mm apart with calibration.world_unit = mm; if the file is "
        "in metres, set calibration.world_unit=m",
        what, spacing_m * 1e3));
  }
}

PipelineResult RunCalibration(const PipelineInput& input, const PipelineOptions& options,
                              const ProgressCallback& progress) {
  std::string why;
  if (!options.IsValid(&why)) throw InputError(why);
  PipelineResult result;
  cv::Size image_size(options.image_size[0], options.image_size[1]);
  if (!input.points_path.empty()) {
    result.points = ReadCalibrationPoints(input.points_path, options.world_unit);
    std::vector<Eigen::Vector3d> world;
    for (const auto& p : result.points) world.push_back(p.world);
    CheckWorldUnit(MedianDotSpacing(world), options.world_unit, input.points_path);
    result.log.push_back(
        fmt::format("{}: {} calibration points", input.points_path, result.points.size()));
    if (image_size.width == 0 || image_size.height == 0) {
      image_size = {0, 0};  // unknown: the camera file claims no size
      result.log.push_back(
          "no calibration.image_size given: the camera file claims no image size (chutelab ptv "
          "takes it from the frames)");
    }
  } else if (!input.plate_path.empty()) {
    const PlateDescription plate = LoadPlateDescription(input.plate_path);
    DotDetectionOptions detection = options.detection;
    detection.polarity = plate.polarity;
    // The plate images are independent: read, detect and match them in parallel (one thread
    // each), then merge in input order. Errors are kept per image and the first one rethrown.
    struct PlateResult {
      cv::Size size;
      std::vector<CalibrationPoint> points;
      std::vector<std::string> log;
      std::exception_ptr error;
    };
    const int count = static_cast<int>(input.plate_images.size());
    std::vector<PlateResult> plates(count);
    ReportProgress(progress, {"calibration dots", 0, count, input.plate_path});
#pragma omp parallel for schedule(dynamic, 1)
    for (int i = 0; i < count; ++i) {
      const PlateImage& plate_image = input.plate_images[i];
      PlateResult& out = plates[i];
      try {
        const cv::Mat image =
            plate_image.image.empty() ? ReadImage(plate_image.path) : plate_image.image;
        out.size = image.size();
        DotDetectionSummary dot_summary;
        const std::vector<Dot> dots = DetectDots(image, detection, &dot_summary);
        GridMatchSummary grid_summary;
        std::vector<GridMatch> matches;
        try {
          matches = MatchPlateGrid(dots, plate, options.grid, &grid_summary);
        } catch (const InputError& e) {
          throw InputError(plate_image.path + ": " + e.what());
        }
        for (const GridMatch& m : matches) {
          const Eigen::Vector2d xy = plate.World(m.row, m.col);
          out.points.push_back({dots[m.dot].centre, {xy.x(), xy.y(), plate_image.z_m}});
        }
        out.log.push_back(fmt::format(
            "{} (Z = {} m): {} dots detected ({} blobs; dropped {} at the border, {} by size, {} "
            "by shape), {} matched to the plate grid, {} left over",
            plate_image.path, plate_image.z_m, dots.size(), dot_summary.blobs,
            dot_summary.dropped_border, dot_summary.dropped_size, dot_summary.dropped_shape,
            grid_summary.matched, grid_summary.unmatched));
        if (grid_summary.orientation_by_convention) {
          out.log.push_back(fmt::format(
              "{}: the marker dots allow two plate orientations and the plate's edges are out of "
              "view; took the one with the plate's columns nearest image +x",
              plate_image.path));
        }
      } catch (...) {
        out.error = std::current_exception();
      }
    }
    cv::Size first_size;
    for (int i = 0; i < count; ++i) {
      if (plates[i].error) std::rethrow_exception(plates[i].error);
      if (i == 0) first_size = plates[i].size;
      if (plates[i].size != first_size) {
        throw InputError(input.plate_images[i].path + ": image size differs from " +
                         input.plate_images[0].path);
      }
      result.points.insert(result.points.end(), plates[i].points.begin(), plates[i].points.end());
      result.log.insert(result.log.end(), plates[i].log.begin(), plates[i].log.end());
    }
    ReportProgress(progress, {"calibration dots", count, count, input.plate_path});
    // A plate moved along Z shows its dots elsewhere (perspective, or the stage's tilt); the same
    // image given for two heights would fit a degenerate model with a fine RMS.
    for (int i = 0; i < count; ++i) {
      for (int j = i + 1; j < count; ++j) {
        std::map<std::pair<double, double>, Eigen::Vector2d> at;
        for (const CalibrationPoint& p : plates[i].points) at[{p.world.x(), p.world.y()}] = p.pixel;
        std::vector<double> shifts;
        for (const CalibrationPoint& p : plates[j].points) {
          const auto it = at.find({p.world.x(), p.world.y()});
          if (it != at.end()) shifts.push_back((it->second - p.pixel).norm());
        }
        if (shifts.size() < 10) continue;
        std::nth_element(shifts.begin(), shifts.begin() + shifts.size() / 2, shifts.end());
        const double median = shifts[shifts.size() / 2];
        if (median < 0.05) {
          throw InputError(fmt::format(
              "{} (Z = {} m) and {} (Z = {} m) show the plate's dots at the same pixels (median "
              "shift {:.3f} px over {} dots): the same image twice? A plate moved along Z shows "
              "them elsewhere",
              input.plate_images[i].path, input.plate_images[i].z_m, input.plate_images[j].path,
              input.plate_images[j].z_m, median, shifts.size()));
        }
      }
    }
    if (image_size.width == 0 || image_size.height == 0) image_size = first_size;
  } else if (!input.target_path.empty()) {
    const NumericTable table = ReadNumericTable(input.target_path, 3);
    std::vector<Eigen::Vector3d> target;
    for (const auto& row : table.rows) {
      target.push_back(MetresPer(options.world_unit) * Eigen::Vector3d(row[0], row[1], row[2]));
    }
    if (target.size() < 4) throw InputError(input.target_path + ": fewer than 4 target dots");
    CheckWorldUnit(MedianDotSpacing(target), options.world_unit, input.target_path);
    const std::vector<CalibrationPoint> start =
        ReadCalibrationPoints(input.start_path, options.world_unit);
    const cv::Mat image = ReadImage(input.target_image);
    if (image_size.width == 0 || image_size.height == 0) image_size = image.size();
    ReportProgress(progress, {"calibration dots", 0, 1, input.target_image});
    TargetImageOptions detection = options.target_image;
    detection.polarity = options.detection.polarity;
    TargetImageSummary summary;
    try {
      result.points = DetectTargetDots(image, target, start, detection, &summary);
    } catch (const InputError& e) {
      throw InputError(input.target_image + ": " + e.what());
    }
    result.target_rejected = summary.rejected;
    result.log.push_back(input.target_image + ": " + summary.BriefReport());
    ReportProgress(progress, {"calibration dots", 1, 1, input.target_image});
  } else {
    throw InputError("calibration: no input (points, plate images or target)");
  }
  result.calibration = Calibrate(result.points, image_size, options.calibrate, progress);
  return result;
}

}  // namespace chutelab::calibration
