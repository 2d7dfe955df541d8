// chutelab: one executable, one subcommand per job. Exit status: 0 success, 2 bad input or
// usage, 1 internal failure.
#include <spdlog/spdlog.h>

#include <algorithm>
#include <csignal>
#include <cstdio>
#include <deque>
#include <filesystem>

#include "chutelab/core/error.h"
#include "chutelab/core/output.h"
#include "chutelab/core/runtime.h"
#include "chutelab/core/version.h"
#include "command.h"
#ifdef CHUTELAB_WITH_DEM
#include "chutelab/dem/ranks.h"
#endif

namespace chutelab::app {

std::vector<CommandSpec>& CommandTable() {
  static std::vector<CommandSpec> table;
  return table;
}

CommonOptions& AddCommonOptions(CLI::App* command) {
  // Commands are set up once per process; the deque keeps the references stable.
  static std::deque<CommonOptions> storage;
  CommonOptions& options = storage.emplace_back();
  command->add_option("--config", options.config_path, "YAML configuration file")
      ->check(CLI::ExistingFile);
  command
      ->add_option("--set", options.overrides,
                   "override one setting: section.key=value (repeatable)")
      ->take_all();
  command->add_option("--threads", options.threads, "worker threads (0 = all cores)")
      ->check(CLI::NonNegativeNumber);
  return options;
}

Config LoadConfig(const CommonOptions& options) {
  Config config = options.config_path.empty() ? Config() : Config::Load(options.config_path);
  config.ApplyOverrides(options.overrides);
  SetThreadCount(options.threads);
  return config;
}

void WriteEffectiveConfig(const Config& config, const std::string& output_path) {
  WriteFileAtomically(output_path + ".config.yaml",
                      std::string("# effective configuration written by chutelab ") + Version() +
                          "\n" + config.EffectiveYaml());
}

}  // namespace chutelab::app

namespace {

// Under mpirun (dem): rank 0 speaks; after an error every rank ends, since the others would wait
// for it forever.
#ifdef CHUTELAB_WITH_DEM
bool QuietRank() { return !chutelab::dem::Ranks::World().root(); }
int Exit(int code) {
  if (code != 0 && chutelab::dem::MpiSession::Distributed()) {
    std::fflush(stderr);
    chutelab::dem::MpiSession::AbortAll(code);
  }
  return code;
}
#else
bool QuietRank() { return false; }
int Exit(int code) { return code; }
#endif

// `--out ''` (an unset shell variable) or a name too long for its temporaries is a usage
// error before any work, on every job and sub-job.
void CheckOutputNames(CLI::App* app) {
  const CLI::Validator output_name(
      [](std::string& path) { return chutelab::OutputNameProblem(path); }, "", "output name");
  for (CLI::Option* option : app->get_options()) {
    const std::string& name = option->get_name();
    if (name == "--out" || name == "--csv") option->check(output_name);
  }
  for (CLI::App* sub : app->get_subcommands({})) CheckOutputNames(sub);
}

}  // namespace

int main(int argc, char** argv) {
  using namespace chutelab;
#ifdef CHUTELAB_WITH_DEM
  const dem::MpiSession mpi(&argc, &argv);
#endif
  CLI::App app{
      "chutelab: granular-flow measurements (PIV, PTV, calibration) and their DEM "
      "validation"};
  app.set_version_flag("--version", std::string("chutelab ") + Version());
  app.require_subcommand(1);
  bool verbose = false, quiet = false;
  app.add_flag("-v,--verbose", verbose, "more log output");
  app.add_flag("-q,--quiet", quiet, "warnings and errors only");
  auto& table = app::CommandTable();
  std::sort(table.begin(), table.end(),
            [](const auto& a, const auto& b) { return std::string(a.name) < b.name; });
  for (const auto& spec : table) spec.setup(app.add_subcommand(spec.name, spec.summary));
  CheckOutputNames(&app);
  // A mistyped job name gets a suggestion instead of CLI11's generic message.
  if (argc > 1 && argv[1][0] != '-') {
    std::vector<std::string> names;
    for (const auto& spec : table) names.emplace_back(spec.name);
    if (std::find(names.begin(), names.end(), argv[1]) == names.end()) {
      const std::string near = NearestName(argv[1], names);
      std::fprintf(stderr, "chutelab: unknown command '%s'%s; see chutelab --help\n", argv[1],
                   near.empty() ? "" : (" (did you mean '" + near + "'?)").c_str());
      return 2;
    }
  }
  InstallStopHandlers();
  app.parse_complete_callback([&] {
    InitLogging(quiet || QuietRank() ? LogLevel::kQuiet
                : verbose            ? LogLevel::kVerbose
                                     : LogLevel::kNormal);
  });
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::fprintf(stderr, "chutelab: %s\n", e.what());
    return Exit(2);
  } catch (const InputError& e) {
    std::fprintf(stderr, "chutelab: error: %s\n", e.what());
    return Exit(2);
  } catch (const IoError& e) {  // a file could not be read or written: a full disk, a quota
    std::fprintf(stderr, "chutelab: error: %s\n", e.what());
    return Exit(2);
  } catch (const app::CheckFailed& e) {
    std::fprintf(stderr, "chutelab: check failed: %s\n", e.what());
    return Exit(3);
  } catch (const Cancelled&) {
    if (StopSignal() != 0) {  // outputs were not put in place; the shell's 128 + signal
      std::fprintf(stderr, "chutelab: stopped by %s; no product written\n",
                   StopSignal() == SIGINT ? "SIGINT" : "SIGTERM");
      return Exit(128 + StopSignal());
    }
    std::fprintf(stderr, "chutelab: cancelled\n");
    return Exit(1);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "chutelab: internal error: %s\n", e.what());
    return Exit(1);
  }
  return 0;
}
