// chutelab ptv: three camera files and three frame sequences -> 3-D tracks (HDF5, optional CSV).
#include <spdlog/spdlog.h>

#include <array>
#include <memory>

#include "chutelab/calibration/camera_model.h"
#include "chutelab/core/error.h"
#include "chutelab/core/image.h"
#include "chutelab/core/output.h"
#include "chutelab/core/progress.h"
#include "chutelab/ptv/pipeline.h"
#include "command.h"

namespace {

struct PtvArgs {
  std::vector<std::string> cameras, frames, masks;
  std::string out, csv;
};

void Run(const chutelab::app::CommonOptions& common, const PtvArgs& args) {
  using namespace chutelab;
  Config config = app::LoadConfig(common);
  ptv::PtvOptions options;
  ptv::ReadPtvOptions(config.Root().Child("ptv"), &options);
  const ConfigNode tracking = config.Root().Child("ptv").Child("tracking");
  const bool dt_given = tracking.Has("dt_s");
  bool dt_force = false;  // a dt_s that disagrees with the recordings' frame rate
  tracking.Get("dt_force", &dt_force);
  config.CheckUnknownKeys();
  if (args.cameras.size() != 3 || args.frames.size() != 3) {
    throw InputError(fmt::format("ptv: give --camera and --frames three times each (got {} and {})",
                                 args.cameras.size(), args.frames.size()));
  }
  if (!args.masks.empty() && args.masks.size() != 3) {
    throw InputError("ptv: give --mask three times (one ROI image per camera) or not at all");
  }
  std::vector<std::unique_ptr<calibration::CameraModel>> models;
  std::vector<ptv::PtvCamera> cameras(3);
  Provenance provenance{"ptv_tracks", config.EffectiveYaml(), {}};
  for (int c = 0; c < 3; ++c) {
    models.push_back(calibration::LoadCameraModel(args.cameras[c]));
    cameras[c].file = args.cameras[c];
    cameras[c].model = models.back().get();
    cameras[c].frames = ImageSequence::FromPattern(args.frames[c]);
    // A camera fitted from points alone claims no image size: it is the frames'.
    if (models.back()->image_size().area() == 0 && cameras[c].frames.size() > 0) {
      models.back()->set_image_size(cameras[c].frames.Read(0).size());
    }
    if (!args.masks.empty()) {
      cameras[c].mask = ReadImage(args.masks[c]);
      if (cameras[c].mask.type() != CV_8UC1) {
        throw InputError(args.masks[c] + ": an ROI mask must be an 8-bit image");
      }
    }
    provenance.inputs.push_back(args.cameras[c]);
    provenance.inputs.push_back(args.frames[c]);
    if (!args.masks.empty()) provenance.inputs.push_back(args.masks[c]);
  }
  // Recordings that state their frame rate (.cine, .mraw) give the tracking's dt.
  const std::array<const ImageSequence*, 3> sequences{&cameras[0].frames, &cameras[1].frames,
                                                      &cameras[2].frames};
  FrameInterval interval = ChooseFrameInterval(sequences, options.tracking.dt_s, dt_given,
                                               "ptv.tracking.dt_s", dt_force);
  if (interval.seconds == 0) {
    interval = {options.tracking.dt_s, "ptv.tracking.dt_s (default)"};
  } else if (!dt_given) {
    spdlog::info("ptv: tracking dt_s = {:g} s from {}", interval.seconds, interval.source);
    // The effective configuration records the value used (a re-read takes it as the default).
    options.tracking.dt_s = interval.seconds;
    ptv::ReadPtvOptions(config.Root().Child("ptv"), &options);
    provenance.config_yaml = config.EffectiveYaml();
  }
  options.tracking.dt_s = interval.seconds;
  std::vector<std::string> inputs = provenance.inputs;
  inputs.push_back(common.config_path);
  for (const auto& camera : cameras) {
    for (std::size_t k = 0; k < camera.frames.size(); ++k) inputs.push_back(camera.frames.path(k));
  }
  const OutputClaim claim({args.out, args.csv}, inputs);
  ptv::TrackWriter writer(args.out, args.csv);
  ProgressPrinter printer;
  const ptv::PtvSummary summary = ptv::RunPtv(cameras, options, &writer, printer.Callback());
  printer.Finish();
  for (const std::string& warning : summary.warnings) spdlog::warn("{}", warning);
  if (options.beads.enabled) spdlog::info("ptv: bead colours {}", summary.bead_colours);
  if (options.auto_settings && !options.beads.enabled) {
    spdlog::info("ptv: measured {}", summary.measured.BriefReport());
    for (const ptv::ChosenSetting& s : summary.chosen) {
      spdlog::info("ptv: chose {} = {} ({})", s.key, s.value, s.why);
    }
    // The effective configuration holds the values used, chosen ones included.
    ptv::PtvOptions used = summary.used;
    ptv::ReadPtvOptions(config.Root().Child("ptv"), &used);
    provenance.config_yaml = config.EffectiveYaml();
  }
  CommitGroup set;  // the tracks, their CSV and config as one set
  writer.Finish(provenance, options.tracking.dt_s, interval.source);
  app::WriteEffectiveConfig(config, args.out);
  set.Commit();
  spdlog::info("ptv: {}", summary.BriefReport());
  spdlog::info("ptv: wrote {} tracks ({} points) to {}", writer.track_count(), writer.point_count(),
               args.out);
}

void Setup(CLI::App* command) {
  auto& common = chutelab::app::AddCommonOptions(command);
  static PtvArgs args;
  command->add_option("--camera", args.cameras, "camera file (YAML), once per camera")
      ->required()
      ->check(CLI::ExistingFile);
  command
      ->add_option(
          "--frames", args.frames,
          "frames of one camera: frame-number pattern ('cam1/%05d.tif') or glob, once per camera")
      ->required();
  command->add_option("--mask", args.masks, "ROI mask per camera (8-bit, non-zero = use)")
      ->check(CLI::ExistingFile);
  command->add_option("--out", args.out, "tracks product (HDF5)")->required();
  command->add_option("--csv", args.csv, "also write the tracks as CSV: id,frame,X,Y,Z");
  command->callback([&common] { Run(common, args); });
}

}  // namespace

CHUTELAB_COMMAND("ptv", "3-D particle tracking: detect, match three cameras, triangulate, track",
                 Setup);
