// chutelab compare --config validation.yaml --out report/ [--inputs DIR] [--samples DIR]
// Experiment vs DEM: summary.json, figures and one self-contained report.html.
#include <spdlog/spdlog.h>

#include <unistd.h>

#include <filesystem>

#include "chutelab/compare/compare.h"
#include "chutelab/compare/report.h"
#include "chutelab/core/error.h"
#include "chutelab/core/output.h"
#include "command.h"

namespace {

struct CompareArgs {
  std::string out, inputs, samples, python;
  bool no_figures = false;
  bool check = false;
};

void Run(const chutelab::app::CommonOptions& common, const CompareArgs& args) {
  using namespace chutelab;
  if (common.config_path.empty()) {
    throw InputError("compare: --config validation.yaml is required");
  }
  Config config = app::LoadConfig(common);
  const std::string config_dir =
      std::filesystem::absolute(common.config_path).parent_path().string();
  compare::CompareOptions options = compare::CompareOptions::FromConfig(
      config.Root().Child("compare"), args.inputs.empty() ? config_dir : args.inputs, args.samples);
  config.CheckUnknownKeys();
  options.config_yaml = config.EffectiveYaml();
  if (!args.python.empty()) options.python = args.python;
  const OutputFolderClaim claim(args.out, {common.config_path});
  ProgressPrinter printer(isatty(fileno(stderr)) != 0);
  const compare::CompareResult result = compare::Compare(options, printer.Callback());
  printer.Finish();
  compare::ReportOptions report;
  if (!args.no_figures) {
    report.script = compare::FindReportScript("/proc/self/exe");
    if (report.script.empty()) {
      throw InputError(
          "compare: report_figures.py not found (looked beside the executable in "
          "../share/chutelab and in the source tree; set CHUTELAB_REPORT_SCRIPT or pass "
          "--no-figures)");
    }
  }
  // The report, its figures, summary.json and the config are one set: staged, then put in place.
  StagedFolder staged(args.out);
  app::WriteEffectiveConfig(config, (std::filesystem::path(staged.path()) / "validation").string());
  const compare::ReportFiles files = compare::WriteReport(result, staged.path(), report);
  staged.Commit(files.members);
  const std::filesystem::path out(args.out);
  spdlog::info("compare: {} rate(s), shift {:.4g} m; verdict {}", result.rates.size(),
               result.shift_m, result.verdict);
  spdlog::info("compare: report {} ({} figures), numbers {}", (out / "report.html").string(),
               files.figures.size(), (out / "summary.json").string());
  if (args.check && !result.pass) throw app::CheckFailed("compare: verdict " + result.verdict);
}

void Setup(CLI::App* command) {
  auto& common = chutelab::app::AddCommonOptions(command);
  static CompareArgs args;
  command->add_option("--out", args.out, "report folder: report.html, summary.json, figures/")
      ->required();
  command->add_option("--inputs", args.inputs,
                      "folder that relative paths of the YAML resolve against (default: the "
                      "config file's folder; compare.base_dir overrides)");
  command->add_option("--samples", args.samples, "value of ${samples_dir} in the YAML's paths");
  command->add_option("--python", args.python, "Python interpreter for the figures");
  command->add_flag("--no-figures", args.no_figures, "skip the figures (no matplotlib needed)");
  command->add_flag("--check", args.check,
                    "exit with status 3 when the verdict fails (the report is written first)");
  command->callback([&common] { Run(common, args); });
}

}  // namespace

CHUTELAB_COMMAND("compare", "experiment vs DEM: metrics, verdict and the HTML validation report",
                 Setup);
