// Reading PIV options from the `piv` section of a configuration.
#pragma once

#include "chutelab/core/config.h"
#include "chutelab/piv/piv.h"

namespace chutelab::piv {

// Reads every key of `node` into *options (absent keys keep the defaults already in *options),
// then throws InputError naming the key if the result is invalid:
//   passes: [{window: 32, overlap: 0.5, iterations: 1}, {window: 16, overlap: 0, iterations: 3}]
//     (the defaults, PaperPasses)
//   tolerance_px, subpixel, interpolation, normalised, smooth_predictor, freeze_within_noise,
//   initial_search, min_mask_fraction,
//   validation: {median_test, median_threshold, median_epsilon, gradient_aware,
//                keep_peak_ratio, keep_max_residual, min_peak_ratio,
//                u_min, u_max, v_min, v_max, replace_iterations}
void ReadPivOptions(const ConfigNode& node, PivOptions* options);

}  // namespace chutelab::piv
