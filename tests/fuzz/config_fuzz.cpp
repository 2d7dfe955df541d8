// Fuzz target: a YAML config and --set overrides, read by every module's options reader. The
// input is the YAML text, then optionally a line "#--set" and one override per line. An accepted
// configuration must be finite: no number in its effective YAML is .nan or .inf.
#include <yaml-cpp/yaml.h>

#include <cmath>
#include <sstream>

#include "chutelab/calibration/pipeline.h"
#include "chutelab/compare/compare.h"
#include "chutelab/core/config.h"
#include "chutelab/dem/scene.h"
#include "chutelab/piv/options.h"
#include "chutelab/ptv/bed_height.h"
#include "chutelab/ptv/pipeline.h"
#include "fuzz_util.h"

namespace {

// A number in `node` that is not finite. Only whole scalars count: ".inf" inside a path is text,
// and so is any quoted scalar.
bool HasNonFiniteNumber(const YAML::Node& node) {
  if (node.IsScalar()) {
    double x = 0;
    return node.Tag() != "!" && YAML::convert<double>::decode(node, x) && !std::isfinite(x);
  }
  for (const auto& item : node) {
    if (HasNonFiniteNumber(node.IsMap() ? item.second : item)) return true;
  }
  return false;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace chutelab;
  const std::string input(reinterpret_cast<const char*>(data), size);
  const std::size_t split = input.find("#--set\n");
  const std::string yaml = input.substr(0, split);
  std::vector<std::string> overrides;
  if (split != std::string::npos) {
    std::istringstream lines(input.substr(split + 7));
    for (std::string line; std::getline(lines, line);) overrides.push_back(line);
  }
  fuzz::ExpectOnlyInputErrors("config", [&] {
    Config config = Config::FromString(yaml, "fuzz.yaml");
    config.ApplyOverrides(overrides);
    const ConfigNode root = config.Root();
    // Each section on its own, so a refusal in one still lets the others run.
    fuzz::ExpectOnlyInputErrors("piv", [&] {
      piv::PivOptions options;
      piv::ReadPivOptions(root.Child("piv"), &options);
    });
    fuzz::ExpectOnlyInputErrors("ptv", [&] {
      ptv::PtvOptions options;
      ptv::ReadPtvOptions(root.Child("ptv"), &options);
    });
    fuzz::ExpectOnlyInputErrors("bedheight", [&] {
      ptv::BedHeightOptions options;
      ptv::ReadBedHeightOptions(root.Child("bedheight"), &options);
    });
    fuzz::ExpectOnlyInputErrors("dem", [&] { dem::SceneOptions::FromConfig(root.Child("dem")); });
    fuzz::ExpectOnlyInputErrors("calibration", [&] {
      calibration::PipelineOptions options;
      calibration::ReadPipelineOptions(root.Child("calibration"), &options);
    });
    fuzz::ExpectOnlyInputErrors("compare", [&] {
      compare::CompareOptions::FromConfig(root.Child("compare"), fuzz::ScratchDir().string());
    });
    fuzz::ExpectOnlyInputErrors("unknown keys", [&] { config.CheckUnknownKeys(); });
    const std::string effective = config.EffectiveYaml();
    if (HasNonFiniteNumber(YAML::Load(effective))) {
      fuzz::Finding("a non-finite number was accepted:\n" + effective);
    }
  });
  return 0;
}
