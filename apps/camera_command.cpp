// chutelab camera project|triangulate: use camera files (docs/cli.md).
#include <spdlog/spdlog.h>

#include <cstdio>
#include <sstream>

#include "chutelab/calibration/camera_model.h"
#include "chutelab/calibration/pipeline.h"
#include "chutelab/core/error.h"
#include "chutelab/core/output.h"
#include "chutelab/core/text_table.h"
#include "command.h"

namespace {

using namespace chutelab;
using namespace chutelab::calibration;

struct CameraArgs {
  std::vector<std::string> cameras;
  std::string points, out;
};

WorldUnit ReadWorldUnit(Config& config) {
  WorldUnit unit = WorldUnit::kMetre;
  config.Root().Child("camera").GetEnum("world_unit", &unit, kWorldUnitNames);
  config.CheckUnknownKeys();
  return unit;
}

void WriteRows(const std::string& path, const std::string& header,
               const std::vector<std::vector<double>>& rows) {
  std::ostringstream out;
  out << "# " << header << "\n";
  char buffer[64];
  for (const auto& row : rows) {
    for (std::size_t i = 0; i < row.size(); ++i) {
      std::snprintf(buffer, sizeof buffer, "%.10g", row[i]);
      out << (i ? " " : "") << buffer;
    }
    out << "\n";
  }
  WriteFileAtomically(path, out.str());
}

void Project(const app::CommonOptions& common, const CameraArgs& args) {
  Config config = app::LoadConfig(common);
  const WorldUnit unit = ReadWorldUnit(config);
  std::vector<std::string> inputs = args.cameras;
  inputs.insert(inputs.end(), {args.points, common.config_path});
  const OutputClaim claim({args.out}, inputs);
  if (args.cameras.size() != 1) throw InputError("camera project: give exactly one --camera");
  const auto camera = LoadCameraModel(args.cameras[0]);
  const NumericTable table = ReadNumericTable(args.points, 3, TableValues::kFinite);
  std::vector<std::vector<double>> rows;
  int outside = 0;
  for (const auto& row : table.rows) {
    const Eigen::Vector3d world = MetresPer(unit) * Eigen::Vector3d(row[0], row[1], row[2]);
    if (!camera->volume().Contains(world, 1e-9)) ++outside;
    const Eigen::Vector2d pixel = camera->Project(world);
    rows.push_back({pixel.x(), pixel.y()});
  }
  WriteRows(args.out, "x y (px) from " + args.cameras[0], rows);
  app::WriteEffectiveConfig(config, args.out);
  if (outside > 0) {
    spdlog::warn("{}: {} of {} points lie outside the calibrated volume of {} (extrapolated)",
                 args.points, outside, rows.size(), args.cameras[0]);
  }
}

void Triangulate(const app::CommonOptions& common, const CameraArgs& args) {
  Config config = app::LoadConfig(common);
  const WorldUnit unit = ReadWorldUnit(config);
  std::vector<std::string> inputs = args.cameras;
  inputs.insert(inputs.end(), {args.points, common.config_path});
  const OutputClaim claim({args.out}, inputs);
  if (args.cameras.size() < 2) throw InputError("camera triangulate: give at least two --camera");
  std::vector<std::unique_ptr<CameraModel>> models;
  std::vector<const CameraModel*> cameras;
  for (const auto& path : args.cameras) {
    models.push_back(LoadCameraModel(path));
    cameras.push_back(models.back().get());
  }
  const std::size_t columns = 2 * cameras.size();
  const NumericTable table = ReadNumericTable(args.points, columns, TableValues::kFinite);
  if (!table.rows.empty() && table.rows[0].size() != columns) {
    throw InputError(args.points + ": expected " + std::to_string(columns) +
                     " columns (x y per camera), got " + std::to_string(table.rows[0].size()));
  }
  std::vector<std::vector<double>> rows;
  std::vector<std::size_t> outside, failed;
  std::vector<Eigen::Vector2d> pixels(cameras.size());
  for (std::size_t r = 0; r < table.rows.size(); ++r) {
    for (std::size_t c = 0; c < cameras.size(); ++c) {
      pixels[c] = {table.rows[r][2 * c], table.rows[r][2 * c + 1]};
    }
    const TriangulatedPoint p = calibration::Triangulate(cameras, pixels);
    const Eigen::Vector3d world = p.world / MetresPer(unit);
    if (!p.converged) failed.push_back(r + 1);
    if (p.converged && !p.inside_volume) outside.push_back(r + 1);
    rows.push_back({world.x(), world.y(), world.z(), p.converged ? p.rms_residual_px : -1.0});
  }
  WriteRows(args.out,
            std::string("X Y Z (") + (unit == WorldUnit::kMillimetre ? "mm" : "m") +
                ") residual_px (-1: did not converge)",
            rows);
  app::WriteEffectiveConfig(config, args.out);
  auto list = [](const std::vector<std::size_t>& v) {
    std::string text;
    for (std::size_t i = 0; i < v.size() && i < 20; ++i)
      text += (i ? ", " : "") + std::to_string(v[i]);
    return text + (v.size() > 20 ? ", ..." : "");
  };
  if (!outside.empty()) {
    spdlog::warn("{}: {} of {} points lie outside the calibrated volume (rows {})", args.points,
                 outside.size(), rows.size(), list(outside));
  }
  if (!failed.empty()) {
    spdlog::warn("{}: {} points did not converge, residual_px = -1 (rows {})", args.points,
                 failed.size(), list(failed));
  }
}

void Setup(CLI::App* command) {
  command->require_subcommand(1);
  static CameraArgs project_args, triangulate_args;
  CLI::App* project = command->add_subcommand("project", "world X Y Z rows -> image x y rows");
  app::CommonOptions& project_common = app::AddCommonOptions(project);
  project->add_option("--camera", project_args.cameras, "camera file (YAML)")
      ->required()
      ->check(CLI::ExistingFile);
  project->add_option("--points", project_args.points, "X Y Z rows (metres; camera.world_unit)")
      ->required()
      ->check(CLI::ExistingFile);
  project->add_option("--out", project_args.out, "x y rows to write")->required();
  project->callback([&project_common] { Project(project_common, project_args); });

  CLI::App* triangulate =
      command->add_subcommand("triangulate", "x y per camera rows -> X Y Z residual_px rows");
  app::CommonOptions& triangulate_common = app::AddCommonOptions(triangulate);
  triangulate->add_option("--camera", triangulate_args.cameras, "camera file (repeat, in order)")
      ->required()
      ->check(CLI::ExistingFile);
  triangulate->add_option("--points", triangulate_args.points, "rows of x y per camera")
      ->required()
      ->check(CLI::ExistingFile);
  triangulate->add_option("--out", triangulate_args.out, "X Y Z residual_px rows to write")
      ->required();
  triangulate->callback(
      [&triangulate_common] { Triangulate(triangulate_common, triangulate_args); });
}

}  // namespace

CHUTELAB_COMMAND("camera", "use camera models: project world points, triangulate image points",
                 Setup);
