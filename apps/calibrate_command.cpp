// chutelab calibrate: one camera model from calibration points, dot-plate images or a 3-D
// target image (docs/cli.md).
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <filesystem>

#include "chutelab/calibration/calibrate.h"
#include "chutelab/calibration/pipeline.h"
#include "chutelab/core/error.h"
#include "chutelab/core/output.h"
#include "command.h"

namespace {

using namespace chutelab;
using namespace chutelab::calibration;

struct CalibrateArgs {
  std::string points, plate, target, start, out, model, name;
  std::vector<std::string> images;
  std::vector<int> image_size;
};

std::string StemOf(const std::string& out) {
  std::filesystem::path path(out);
  return (path.parent_path() / path.stem()).string();
}

void Run(const app::CommonOptions& common, const CalibrateArgs& args) {
  Config config = app::LoadConfig(common);
  if (!args.model.empty()) config.ApplyOverride("calibration.model=" + args.model);
  if (!args.image_size.empty()) {
    config.ApplyOverride(
        fmt::format("calibration.image_size=[{}, {}]", args.image_size[0], args.image_size[1]));
  }
  const ConfigNode node = config.Root().Child("calibration");
  PipelineOptions options;
  ReadPipelineOptions(node, &options);
  std::string name =
      args.name.empty() ? std::filesystem::path(args.out).stem().string() : args.name;
  node.Get("name", &name);
  config.CheckUnknownKeys();

  const int modes = !args.points.empty() + !args.plate.empty() + !args.target.empty();
  if (modes != 1) {
    throw InputError("calibrate: give exactly one of --points, --plate or --target");
  }
  ProgressPrinter printer;
  PipelineInput input;
  std::vector<std::string> inputs;
  if (!args.points.empty()) {
    if (!args.images.empty() || !args.start.empty()) {
      throw InputError("calibrate --points: --image and --start do not apply");
    }
    input.points_path = args.points;
    inputs.push_back(args.points);
  } else if (!args.plate.empty()) {
    if (args.images.empty())
      throw InputError("calibrate --plate: give at least one --image Z=IMAGE");
    if (!args.start.empty()) throw InputError("calibrate --plate: --start does not apply");
    input.plate_path = args.plate;
    inputs.push_back(args.plate);
    for (const auto& spec : args.images) {
      const auto equals = spec.find('=');
      if (equals == std::string::npos) {
        throw InputError("--image " + spec + ": expected Z=IMAGE (Z in metres)");
      }
      PlateImage image;
      try {
        std::size_t used = 0;
        image.z_m = std::stod(spec.substr(0, equals), &used);
        if (used != equals) throw std::invalid_argument("trailing");
      } catch (const std::exception&) {
        throw InputError("--image " + spec + ": Z before '=' is not a number");
      }
      image.path = spec.substr(equals + 1);
      input.plate_images.push_back(image);
      inputs.push_back(image.path);
    }
  } else {
    if (args.images.size() != 1) throw InputError("calibrate --target: give exactly one --image");
    if (args.start.empty()) throw InputError("calibrate --target: --start manual.txt is required");
    input.target_path = args.target;
    input.target_image = args.images[0];
    input.start_path = args.start;
    inputs = {args.target, args.images[0], args.start};
  }

  std::vector<std::string> claimed = inputs;
  claimed.push_back(common.config_path);
  const OutputClaim claim(
      {args.out, StemOf(args.out) + "_report.md", StemOf(args.out) + "_residuals.png"}, claimed);
  PipelineResult result = RunCalibration(input, options, printer.Callback());
  printer.Finish();
  result.calibration.model->set_name(name);
  Provenance provenance{"camera_model", config.EffectiveYaml(), inputs};
  CommitGroup set;  // the camera, its config, report and residual plot as one set
  SaveCameraModel(*result.calibration.model, args.out, provenance);
  app::WriteEffectiveConfig(config, args.out);
  const auto report = WriteCalibrationReport(result.calibration, result.points, StemOf(args.out),
                                             result.target_rejected);
  set.Commit();
  for (const auto& line : result.log) spdlog::info("{}", line);
  spdlog::info("{}", result.calibration.summary.BriefReport());
  spdlog::info("{}", result.calibration.selection_reason);
  spdlog::info("wrote {}, {}, {}", args.out, report[0], report[1]);
}

void Setup(CLI::App* command) {
  static CalibrateArgs args;
  app::CommonOptions& common = app::AddCommonOptions(command);
  command->add_option("--points", args.points, "fit from given 'x y X Y Z' rows")
      ->check(CLI::ExistingFile);
  command->add_option("--plate", args.plate, "dot-plate description (YAML)")
      ->check(CLI::ExistingFile);
  command->add_option("--target", args.target, "3-D target: one 'X Y Z' row per dot")
      ->check(CLI::ExistingFile);
  command->add_option("--image", args.images,
                      "plate image as Z=IMAGE (Z in metres; repeat per plate height), or the "
                      "target image with --target");
  command->add_option("--start", args.start, "hand-picked 'x y X Y Z' rows (>= 4) to start from")
      ->check(CLI::ExistingFile);
  command
      ->add_option("--image-size", args.image_size,
                   "W H: the camera's image size in px (= calibration.image_size; for --points, "
                   "without it the camera file claims no size)")
      ->expected(2);
  command->add_option("--model", args.model, "auto (cross-validated), soloff or pinhole");
  command->add_option("--name", args.name, "camera name (default: the --out file stem)");
  command->add_option("--out", args.out, "camera file to write (YAML)")->required();
  command->callback([&common] { Run(common, args); });
}

}  // namespace

CHUTELAB_COMMAND("calibrate", "fit a camera model from dot-plate images or calibration points",
                 Setup);
