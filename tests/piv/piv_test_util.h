// Shared helpers of the PIV tests: errors against synthetic truth.
#pragma once

#include <algorithm>
#include <cmath>

#include "chutelab/piv/piv.h"
#include "chutelab/synth/particle_images.h"

namespace chutelab::piv::testing {

struct FieldError {
  double rms = 0.0;     // px, over both components (sqrt of mean |e|^2)
  double bias_u = 0.0;  // mean error, px
  double bias_v = 0.0;
  double max_error = 0.0;
  double outlier_fraction = 0.0;  // |e| > 0.5 px
  int beyond_1px = 0;             // nodes with |e| > 1 px
  int nodes = 0;
};

// Error at the nodes at least `border` px inside the image (the issue excludes a one-window
// border), ignoring nothing else: replaced vectors count. The truth is the flow at the node, or
// with `window` > 1 its mean over the node's `window` x `window` px (pixel centres): what a
// window measures where the flow changes across it.
inline FieldError ErrorAgainst(const PivField& field, const synth::AnalyticFlow& flow, int width,
                               int height, double border, int window = 1) {
  FieldError e;
  double sum2 = 0.0, su = 0.0, sv = 0.0;
  int outliers = 0;
  for (int j = 0; j < field.ny; ++j) {
    for (int i = 0; i < field.nx; ++i) {
      const double x = field.x[i], y = field.y[j];
      if (x < border || y < border || x > width - 1 - border || y > height - 1 - border) continue;
      Eigen::Vector2d truth = Eigen::Vector2d::Zero();
      for (int b = 0; b < window; ++b) {
        for (int a = 0; a < window; ++a) {
          truth += flow.Displacement(x - 0.5 * (window - 1) + a, y - 0.5 * (window - 1) + b);
        }
      }
      truth /= window * window;
      const std::size_t k = field.Index(i, j);
      const double du = field.u[k] - truth.x(), dv = field.v[k] - truth.y();
      const double norm = std::hypot(du, dv);
      sum2 += norm * norm;
      su += du;
      sv += dv;
      e.max_error = std::max(e.max_error, norm);
      outliers += norm > 0.5;
      e.beyond_1px += norm > 1.0;
      ++e.nodes;
    }
  }
  if (e.nodes == 0) return e;
  e.rms = std::sqrt(sum2 / e.nodes);
  e.bias_u = su / e.nodes;
  e.bias_v = sv / e.nodes;
  e.outlier_fraction = static_cast<double>(outliers) / e.nodes;
  return e;
}

}  // namespace chutelab::piv::testing
