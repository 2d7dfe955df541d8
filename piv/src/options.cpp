#include "chutelab/piv/options.h"

#include <fmt/format.h>

#include "chutelab/core/error.h"

namespace chutelab::piv {

std::vector<PassOptions> PaperPasses() {
  std::vector<PassOptions> passes(2);
  passes[0].window = 32;
  passes[0].overlap = 0.5;
  passes[0].iterations = 1;
  passes[1].window = 16;
  passes[1].overlap = 0.0;
  passes[1].iterations = 3;
  return passes;
}

bool PivOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& text) {
    if (why) *why = text;
    return false;
  };
  if (passes.empty()) return fail("passes: at least one pass is needed");
  for (std::size_t p = 0; p < passes.size(); ++p) {
    const PassOptions& pass = passes[p];
    if (pass.window < 8 || pass.window > 1024)
      return fail(fmt::format("passes[{}].window = {}: must be in [8, 1024]", p, pass.window));
    if (!(pass.overlap >= 0.0 && pass.overlap < 1.0))
      return fail(fmt::format("passes[{}].overlap = {}: must be in [0, 1)", p, pass.overlap));
    if (pass.iterations < 1 || pass.iterations > 100)
      return fail(
          fmt::format("passes[{}].iterations = {}: must be in [1, 100]", p, pass.iterations));
  }
  if (!(tolerance_px >= 0))
    return fail(fmt::format("tolerance_px = {}: must be >= 0", tolerance_px));
  if (!(min_mask_fraction > 0 && min_mask_fraction <= 1))
    return fail(fmt::format("min_mask_fraction = {}: must be in (0, 1]", min_mask_fraction));
  return validation.IsValid(why);
}

void ReadPivOptions(const ConfigNode& node, PivOptions* options) {
  const std::vector<PassOptions> defaults = options->passes;
  const std::vector<ConfigNode> passes = node.ChildList("passes", defaults.size());
  options->passes.clear();
  for (std::size_t p = 0; p < passes.size(); ++p) {
    // A pass the user lists keeps the default pass at its position as its defaults.
    PassOptions pass = p < defaults.size() ? defaults[p] : PassOptions{};
    passes[p].Get("window", &pass.window);
    passes[p].Get("overlap", &pass.overlap);
    passes[p].Get("iterations", &pass.iterations);
    options->passes.push_back(pass);
  }
  node.Get("tolerance_px", &options->tolerance_px);
  node.GetEnum("subpixel", &options->subpixel, kSubpixelNames);
  node.GetEnum("interpolation", &options->interpolation, kInterpolationNames);
  node.Get("normalised", &options->normalised);
  node.Get("smooth_predictor", &options->smooth_predictor);
  node.Get("freeze_within_noise", &options->freeze_within_noise);
  node.Get("initial_search", &options->initial_search);
  node.Get("min_mask_fraction", &options->min_mask_fraction);
  const ConfigNode v = node.Child("validation");
  ValidationOptions& val = options->validation;
  v.Get("median_test", &val.median_test);
  v.Get("median_threshold", &val.median_threshold);
  v.Get("median_epsilon", &val.median_epsilon);
  v.Get("gradient_aware", &val.gradient_aware);
  v.Get("keep_peak_ratio", &val.keep_peak_ratio);
  v.Get("keep_max_residual", &val.keep_max_residual);
  v.Get("min_peak_ratio", &val.min_peak_ratio);
  v.Get("u_min", &val.u_min);
  v.Get("u_max", &val.u_max);
  v.Get("v_min", &val.v_min);
  v.Get("v_max", &val.v_max);
  v.Get("replace_iterations", &val.replace_iterations);
  std::string why;
  if (!options->IsValid(&why)) {
    // `why` starts with the key's path inside this section ("passes[1].window = 4: ...").
    std::string prefix = node.PathOf("_");
    prefix.pop_back();
    throw InputError(node.SourceFor(why) + ": " + prefix + why);
  }
}

}  // namespace chutelab::piv
