#include "chutelab/piv/options.h"

#include "chutelab/core/error.h"

namespace chutelab::piv {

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
