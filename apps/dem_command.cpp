// chutelab dem --config scene.yaml --out run.h5 [--set dem.rpm=16] [--restart run.h5.checkpoint.h5]
//              [--other-rate]
// chutelab dem import --config scene.yaml --out run.h5 DUMP... (another code's dumps as a run)
// chutelab dem describe --config scene.yaml [--out scene.json] (the derived scene, for peers)
#include <spdlog/spdlog.h>

#include <nlohmann/json.hpp>

#include <unistd.h>

#include <iostream>
#include <numbers>
#include <optional>

#include "chutelab/core/error.h"
#include "chutelab/core/output.h"
#include "chutelab/dem/contact.h"
#include "chutelab/dem/dump_import.h"
#include "chutelab/dem/ranks.h"
#include "chutelab/dem/scene.h"
#include "command.h"

namespace {

using namespace chutelab;

void SetupImport(CLI::App* command) {
  auto& common = app::AddCommonOptions(command);
  static std::string out_path;
  static std::vector<std::string> dumps;
  command->add_option("--out", out_path, "run file (HDF5, kind dem_run)")->required();
  command
      ->add_option("dumps", dumps,
                   "LAMMPS/LIGGGHTS dump custom files (text or binary), in time order")
      ->required()
      ->check(CLI::ExistingFile);
  command->callback([&common] {
    Config config = app::LoadConfig(common);
    const auto scene = dem::SceneOptions::FromConfig(config.Root().Child("dem"));
    dem::DumpImportOptions options;
    const ConfigNode import = config.Root().Child("import");
    options.Read(import);
    config.CheckUnknownKeys();
    std::string why;
    if (!options.IsValid(&why)) throw InputError(import.SourceFor(why) + ": " + why);
    std::vector<std::string> inputs = dumps;
    inputs.push_back(common.config_path);
    const OutputClaim claim({out_path}, inputs);
    ProgressPrinter printer(isatty(fileno(stderr)) != 0);
    CommitGroup set;  // the run file and its config as one set
    const auto summary = dem::ImportDumps(scene, dumps, options, out_path, printer.Callback(),
                                          config.EffectiveYaml());
    printer.Finish();
    app::WriteEffectiveConfig(config, out_path);
    set.Commit();
    for (const auto& warning : summary.warnings) spdlog::warn("{}", warning);
    spdlog::info("{}", summary.BriefReport());
  });
}

nlohmann::json Vector(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

nlohmann::json Contact(const dem::ContactOptions& options, double k_n, double m_star) {
  const dem::ContactCoefficients c = dem::CoefficientsFromRestitution(options, k_n, m_star);
  return {{"m_star", m_star},
          {"k_n", c.k_n},
          {"eta_n", c.eta_n},
          {"k_t", c.k_t},
          {"eta_t", c.eta_t},
          {"mu", c.mu},
          {"e_n", options.restitution_normal},
          {"e_t", options.restitution_tangential},
          {"tangential", std::string(EnumToString(
                             dem::kTangentialModelNames,
                             c.tangential ? options.tangential : dem::TangentialModel::kNone))},
          {"contact_time", dem::ContactTime(c.k_n, c.eta_n, m_star)}};
}

// The scene after Derive, with the numbers a peer's input needs (bench/dem/liggghts).
nlohmann::json Describe(const dem::SceneOptions& s) {
  const double d = s.particle_diameter;
  const double m = s.particle_density * std::numbers::pi / 6 * d * d * d;
  double slab_depth = 0;
  nlohmann::json slab = nlohmann::json::array();
  const auto positions = dem::FeedSlab(s, &slab_depth);
  for (const auto& p : positions) slab.push_back(Vector(p));
  const double slab_mass = m * static_cast<double>(positions.size());
  const auto& e = s.engine;
  return {
      {"kind", "dem_scene"},
      {"frame", "chute: x across, y up from the lowest line (axis at y = radius), z down the axis"},
      {"dt", e.dt},
      {"integrator", std::string(EnumToString(dem::kIntegratorNames, e.integrator))},
      {"skin", e.skin},
      {"end_time", s.run.end_time},
      {"rpm", s.chute.rpm},
      {"gravity", Vector(e.gravity)},
      {"frame_omega", Vector(e.frame_omega)},
      {"axis_point", Vector(e.axis_point)},
      {"chute",
       {{"radius", s.chute.radius},
        {"inclination_deg", s.chute.inclination_deg},
        {"z_start", s.chute.z_start},
        {"z_outlet", s.chute.z_outlet}}},
      {"box", {{"lo", Vector(e.box_lo)}, {"hi", Vector(e.box_hi)}}},
      {"particle", {{"diameter", d}, {"density", s.particle_density}, {"mass", m}}},
      {"contact",
       {{"particle_particle", Contact(e.particle_particle, e.k_n_particle, m / 2)},
        {"particle_wall", Contact(e.particle_wall, e.k_n_wall, m)}}},
      {"feed",
       {{"mass_rate", s.feed.mass_rate},
        {"velocity", Vector(s.feed.velocity)},
        {"slab", slab},
        {"slab_depth", slab_depth},
        {"slab_mass", slab_mass},
        {"slab_period", s.feed.mass_rate > 0 ? slab_mass / s.feed.mass_rate : 0.0},
        {"tracer_fraction", s.feed.tracer_fraction},
        {"seed", s.feed.seed}}},
      {"run",
       {{"sample_interval", s.run.sample_interval},
        {"average_time", s.run.average_time},
        {"stop_when_steady", s.run.stop_when_steady},
        {"snapshot_interval", s.run.snapshot_interval},
        {"tracer_interval", s.run.tracer_interval}}},
      {"fields", {{"nx", s.fields.nx}, {"ny", s.fields.ny}, {"nz", s.fields.nz}}}};
}

void SetupDescribe(CLI::App* command) {
  auto& common = app::AddCommonOptions(command);
  static std::string out_path;
  command->add_option("--out", out_path, "JSON file (default: standard output)");
  command->callback([&common] {
    Config config = app::LoadConfig(common);
    auto scene = dem::SceneOptions::FromConfig(config.Root().Child("dem"));
    config.CheckUnknownKeys();
    scene.Derive();
    const std::string text = Describe(scene).dump(2) + "\n";
    if (out_path.empty()) {
      std::cout << text;
      return;
    }
    const OutputClaim claim({out_path}, {common.config_path});
    WriteFileAtomically(out_path, text);
  });
}

void Setup(CLI::App* command) {
  auto& common = app::AddCommonOptions(command);
  static std::string out_path;
  static std::string restart_path;
  // Required for a run (checked below: `dem import` and `dem describe` have their own).
  command->add_option("--out", out_path, "run file (HDF5); an XDMF sidecar is written beside it");
  static bool other_rate = false;
  command->add_option("--restart", restart_path, "continue from a checkpoint of the same scene")
      ->check(CLI::ExistingFile);
  command
      ->add_flag("--other-rate", other_rate,
                 "with --restart: the checkpoint may be of another dem.rpm (start from a "
                 "neighbouring rate's steady bed)")
      ->needs("--restart");
  SetupImport(command->add_subcommand(
      "import", "LAMMPS/LIGGGHTS dump custom files as a chutelab DEM run (fields for compare)"));
  SetupDescribe(command->add_subcommand(
      "describe", "print the derived scene as JSON (coefficients, frame, feed slab) for peers"));
  command->callback([&common, command] {
    if (!command->get_subcommands().empty()) return;
    if (out_path.empty()) throw InputError("dem: --out is required");
    Config config = app::LoadConfig(common);
    const auto scene = dem::SceneOptions::FromConfig(config.Root().Child("dem"));
    config.CheckUnknownKeys();
    // Under mpirun every rank runs the scene; rank 0 claims and writes the outputs.
    const bool root = dem::Ranks::World().root();
    std::optional<OutputClaim> claim;
    if (root)
      claim.emplace(std::vector<std::string>{out_path},
                    std::vector<std::string>{common.config_path, restart_path});
    ProgressPrinter printer(root && isatty(fileno(stderr)) != 0);
    // The run file, its .xdmf and config as one set (checkpoints are committed as they come).
    std::optional<CommitGroup> set;
    if (root) set.emplace();
    const auto summary =
        dem::RunScene(scene, out_path, printer.Callback(), config.EffectiveYaml(), restart_path,
                      other_rate ? dem::RestartScene::kOtherRate : dem::RestartScene::kSame);
    printer.Finish();
    if (!root) return;
    app::WriteEffectiveConfig(config, out_path);
    set->Commit();
    spdlog::info("{}", summary.BriefReport());
  });
}

}  // namespace

CHUTELAB_COMMAND("dem", "simulate the rotating chute (soft-sphere DEM in the co-rotating frame)",
                 Setup);
