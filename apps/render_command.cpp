// chutelab render: synthetic recordings with exact truth (synth/recordings.h). Each is written
// as one set: staged inside --out and moved into place when whole (core StagedFolder).
//   chutelab render piv --out DIR [--config render.yaml]      PIV image pairs + truth.csv
//   chutelab render tracers --rig rig.yaml --out DIR          3-camera tracer frames + truth
//   chutelab render plates --rig rig.yaml --out DIR           dot plates at several heights
//   chutelab render dem --run run.h5 --out DIR [--config]    a DEM run as the lab records it
#include <spdlog/spdlog.h>

#include <list>

#include "chutelab/core/output.h"
#include "chutelab/synth/recordings.h"
#include "command.h"

namespace chutelab::app {
namespace {

struct RenderArgs {
  CommonOptions* common = nullptr;
  std::string rig, run, out;
};

void RenderPiv(const RenderArgs& args) {
  Config config = LoadConfig(*args.common);
  const auto options = synth::AnalyticPivOptions::FromConfig(config.Root().Child("render_piv"));
  config.CheckUnknownKeys();
  const OutputFolderClaim claim(args.out, {args.common->config_path});
  StagedFolder staged(args.out);
  synth::RecordAnalyticPiv(options, staged.path());
  WriteEffectiveConfig(config, staged.path() + "/render_piv");
  staged.Commit();
  spdlog::info("wrote {} {} image pairs and truth.csv to {}", options.pairs,
               EnumToString(synth::kSurfaceKindNames, options.kind), args.out);
}

void RenderTracers(const RenderArgs& args) {
  Config config = LoadConfig(*args.common);
  const auto rig = synth::LoadRig(args.rig);
  const auto options =
      synth::TracerRecordingOptions::FromConfig(config.Root().Child("render_tracers"));
  config.CheckUnknownKeys();
  const OutputFolderClaim claim(args.out, {args.common->config_path, args.rig});
  StagedFolder staged(args.out);
  synth::RecordTracers(options, rig, staged.path());
  WriteEffectiveConfig(config, staged.path() + "/render_tracers");
  staged.Commit();
  spdlog::info("wrote {} frames for {} cameras to {}", options.set.frames, rig.size(), args.out);
}

// Dot-plate images for every camera of a rig at several plate heights Z, the plate description
// that `chutelab calibrate --plate` reads, and the exact image position of every dot.
void RenderPlates(const RenderArgs& args) {
  Config config = LoadConfig(*args.common);
  const auto rig = synth::LoadRig(args.rig);
  const auto options =
      synth::PlateRecordingOptions::FromConfig(config.Root().Child("render_plates"));
  config.CheckUnknownKeys();
  const OutputFolderClaim claim(args.out, {args.common->config_path, args.rig});
  StagedFolder staged(args.out);
  synth::RecordPlates(options, rig, staged.path());
  WriteEffectiveConfig(config, staged.path() + "/render_plates");
  staged.Commit();
  spdlog::info("wrote {} plate images for {} cameras to {}", options.heights_m.size() * rig.size(),
               rig.size(), args.out);
}

void RenderDem(const RenderArgs& args) {
  Config config = LoadConfig(*args.common);
  const auto options = synth::DemRecordingOptions::FromConfig(config.Root().Child("render_dem"));
  config.CheckUnknownKeys();
  const OutputFolderClaim claim(
      args.out, {args.common->config_path, args.run, options.piv.rig, options.ptv.rig});
  StagedFolder staged(args.out);
  const std::vector<std::string> lines = synth::RecordDem(options, args.run, staged.path());
  WriteEffectiveConfig(config, staged.path() + "/render_dem");
  staged.Commit();
  for (std::string line : lines) {  // they name the staging folder
    for (std::size_t at; (at = line.find(staged.path())) != std::string::npos;) {
      line.replace(at, staged.path().size(), args.out);
    }
    spdlog::info("{}", line);
  }
}

// A subcommand with --out, and --rig or --run when `input` names one.
void AddRender(CLI::App* command, const char* name, const char* summary, const char* input,
               const char* input_help, void (*run)(const RenderArgs&)) {
  CLI::App* sub = command->add_subcommand(name, summary);
  static std::list<RenderArgs> all;  // as long as the command table; a list keeps addresses
  RenderArgs* args = &all.emplace_back();
  args->common = &AddCommonOptions(sub);
  if (input != nullptr) {
    std::string& target = std::string(input) == "--rig" ? args->rig : args->run;
    sub->add_option(input, target, input_help)->required()->check(CLI::ExistingFile);
  }
  sub->add_option("--out", args->out, "output folder")->required();
  sub->callback([args, run] { run(*args); });
}

void Setup(CLI::App* command) {
  AddRender(command, "plates",
            "dot-plate images at several heights for every camera of a rig + exact dots", "--rig",
            "camera rig YAML", RenderPlates);
  command->require_subcommand(1);
  AddRender(command, "piv", "PIV image pairs of an analytic flow + truth.csv", nullptr, nullptr,
            RenderPiv);
  AddRender(command, "tracers",
            "tracer frames of a chute-like stream for a camera rig + exact tracks", "--rig",
            "camera rig YAML", RenderTracers);
  AddRender(command, "dem",
            "a DEM run as the lab's cameras record it: PIV pairs + PTV frames + truth", "--run",
            "DEM run file of chutelab dem (HDF5)", RenderDem);
}

}  // namespace
}  // namespace chutelab::app

CHUTELAB_COMMAND("render", "synthetic recordings with exact truth (PIV pairs, tracer frames)",
                 chutelab::app::Setup);
