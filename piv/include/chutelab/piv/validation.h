// Outlier detection and replacement on a PIV grid.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace chutelab::piv {

// Per-node flag stored in products: DESIGN.md's PIV field contract.
enum Flag : std::uint8_t {
  kValid = 0,     // measured and passed validation
  kReplaced = 1,  // rejected and replaced by the average of its neighbours (on deformed
                  // iterations plus the predictor's curvature there)
  kInvalid = 2,   // masked, or rejected with no valid neighbour to replace it (u = v = 0)
};

struct ValidationOptions {
  // Normalised median test (Westerweel & Scarano 2005, Exp. Fluids 39:1096): residual of each
  // vector to the median of its 3x3 neighbours, divided by the median neighbour residual plus
  // `median_epsilon`; rejected above `median_threshold`. The two components' normalised residuals
  // are combined as sqrt(r_u^2 + r_v^2).
  bool median_test = true;
  double median_threshold = 2.0;
  double median_epsilon = 0.1;  // px
  // Gradient-aware median test: where the grid under-resolves the flow, a vector the test
  // rejects is kept when its correlation peak is strong (peak ratio >= keep_peak_ratio), since a
  // replacement would be worse than the measurement. Under-resolved: over the field, nodes are
  // predicted by their neighbours (the median of opposite neighbours' means, less what the same
  // prediction misses on the deforming predictor) worse than median_epsilon, the median misfit.
  // A vector whose own misfit exceeds keep_max_residual times its neighbours' is still rejected.
  // In turbulence sampled at four nodes a wavelength the plain test rejected a fifth of the
  // correct vectors (bench/RESULTS.md, issue 34).
  bool gradient_aware = true;
  double keep_peak_ratio = 1.5;
  double keep_max_residual = 8.0;
  // Reject vectors whose correlation peak ratio is below this (1 = off).
  double min_peak_ratio = 1.0;
  // Optional global limits, px per pair (inactive while min >= max).
  double u_min = 0.0, u_max = 0.0, v_min = 0.0, v_max = 0.0;
  // Iterative neighbour-average replacement: at most this many sweeps.
  int replace_iterations = 10;

  bool IsValid(std::string* why) const;
};

// A field under validation: nx x ny nodes, row-major.
struct NodeField {
  int nx = 0, ny = 0;
  std::vector<double> u, v;
  std::vector<float> peak_ratio;
  // The deforming predictor at the nodes (empty without one): the gradient-aware test measures
  // the neighbours' misfit on the field minus what the predictor's own curvature explains, and
  // the replacement of a deformed iteration adds that curvature.
  std::vector<double> predictor_u, predictor_v;
  // In: kValid for candidates, kReplaced for nodes already rejected (e.g. no texture: they are
  // replaced, not tested), kInvalid for masked nodes. Out: the final Flag.
  std::vector<std::uint8_t> flag;
};

struct ValidationCounts {
  int rejected = 0;  // by any test
  int replaced = 0;  // filled by neighbours
  int unfilled = 0;  // rejected with nothing to fill from: now kInvalid
};

// Marks rejected nodes (peak ratio, global limits, then the median test on what is left) and
// replaces them; kInvalid nodes on input are neither tested, used as neighbours nor filled.
ValidationCounts ValidateAndReplace(const ValidationOptions& options, NodeField* field);

}  // namespace chutelab::piv
