// The `chutelab` command table. Each subcommand lives in its own apps/<name>_command.cpp and
// registers itself with CHUTELAB_COMMAND, so adding one touches no shared file.
#pragma once

#include <CLI/CLI.hpp>

#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

#include "chutelab/core/config.h"
#include "chutelab/core/progress.h"

namespace chutelab::app {

// Options every job takes: --config, --set (repeatable), --threads.
struct CommonOptions {
  std::string config_path;
  std::vector<std::string> overrides;
  int threads = 0;
};

// Adds --config/--set/--threads to `command`; the returned struct is filled at parse time.
CommonOptions& AddCommonOptions(CLI::App* command);
// Loads --config (or an empty config), applies --set, applies --threads.
Config LoadConfig(const CommonOptions& options);
// Writes the effective configuration as `<output>.config.yaml` beside an output file.
void WriteEffectiveConfig(const Config& config, const std::string& output_path);

// A job that ran to the end but whose result fails a check the user asked for (e.g.
// `compare --check` with a failing verdict): exit status 3, after every output is written.
struct CheckFailed : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct CommandSpec {
  const char* name;
  const char* summary;
  // Adds options to `command` and sets its callback (which may throw InputError).
  std::function<void(CLI::App* command)> setup;
};

std::vector<CommandSpec>& CommandTable();

struct CommandRegistrar {
  explicit CommandRegistrar(CommandSpec spec) { CommandTable().push_back(std::move(spec)); }
};

}  // namespace chutelab::app

#define CHUTELAB_COMMAND_CONCAT_(a, b) a##b
#define CHUTELAB_COMMAND_CONCAT(a, b) CHUTELAB_COMMAND_CONCAT_(a, b)
// CHUTELAB_COMMAND("piv", "measure displacement fields", [](CLI::App* c) { ... });
#define CHUTELAB_COMMAND(name, summary, setup)                            \
  static const ::chutelab::app::CommandRegistrar CHUTELAB_COMMAND_CONCAT( \
      kCommand, __LINE__)(::chutelab::app::CommandSpec{name, summary, setup})
