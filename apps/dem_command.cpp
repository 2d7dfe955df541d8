// chutelab dem --config scene.yaml --out run.h5 [--set dem.rpm=16] [--restart run.h5.checkpoint.h5]
#include <spdlog/spdlog.h>

#include <unistd.h>

#include <optional>

#include "chutelab/core/error.h"
#include "chutelab/core/output.h"
#include "chutelab/dem/ranks.h"
#include "chutelab/dem/scene.h"
#include "command.h"

namespace {

void Setup(CLI::App* command) {
  auto& common = chutelab::app::AddCommonOptions(command);
  static std::string out_path;
  static std::string restart_path;
  command->add_option("--out", out_path, "run file (HDF5); an XDMF sidecar is written beside it")
      ->required();
  command->add_option("--restart", restart_path, "continue from a checkpoint of the same scene")
      ->check(CLI::ExistingFile);
  command->callback([&common] {
    chutelab::Config config = chutelab::app::LoadConfig(common);
    const auto scene = chutelab::dem::SceneOptions::FromConfig(config.Root().Child("dem"));
    config.CheckUnknownKeys();
    // Under mpirun every rank runs the scene; rank 0 claims and writes the outputs.
    const bool root = chutelab::dem::Ranks::World().root();
    std::optional<chutelab::OutputClaim> claim;
    if (root)
      claim.emplace(std::vector<std::string>{out_path},
                    std::vector<std::string>{common.config_path, restart_path});
    chutelab::ProgressPrinter printer(root && isatty(fileno(stderr)) != 0);
    const auto summary = chutelab::dem::RunScene(scene, out_path, printer.Callback(),
                                                 config.EffectiveYaml(), restart_path);
    printer.Finish();
    if (!root) return;
    chutelab::app::WriteEffectiveConfig(config, out_path);
    spdlog::info("{}", summary.BriefReport());
  });
}

}  // namespace

CHUTELAB_COMMAND("dem", "simulate the rotating chute (soft-sphere DEM in the co-rotating frame)",
                 Setup);
