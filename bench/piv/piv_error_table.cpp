// Speed against error: runs PIV settings on synthetic pairs with exact truth and prints RMS
// error, max |bias| and time per megapixel pair.
//
//   piv_error_table table 512      # the speed-vs-error table of RESULTS.md (markdown)
//   piv_error_table sweep 256      # ideal tracers, shifts 0-2 px (default settings)
//   piv_error_table cases 256      # vortex, shear, noise/loss, 8 px shift, sinusoid; 3 seeds
//   piv_error_table granular 256   # granular-surface images, 6 px beads
// Further positional arguments (sweep/cases/granular): interpolation index, last-pass
// iterations, particle diameter, sub-pixel index. Environment knobs for experiments: P1IT (first
// pass iterations), NOSMOOTH, FINAL32 (64/50 % then 32/50 %), GAUSS_SHEET.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <string>
#include <vector>

#include "chutelab/piv/piv.h"
#include "chutelab/synth/particle_images.h"

namespace {

using namespace chutelab;

struct Error {
  double rms = 0, bias_u = 0, bias_v = 0, max_abs = 0, outliers = 0;
};

// Error against truth over nodes at least one final window from the border.
Error Measure(const piv::PivField& field, const synth::AnalyticFlow& flow, int width, int height,
              int border) {
  Error e;
  double sum2 = 0, su = 0, sv = 0;
  int n = 0, out = 0;
  for (int j = 0; j < field.ny; ++j) {
    for (int i = 0; i < field.nx; ++i) {
      const double x = field.x[i], y = field.y[j];
      if (x < border || y < border || x > width - 1 - border || y > height - 1 - border) continue;
      const auto truth = flow.Displacement(x, y);
      const std::size_t k = field.Index(i, j);
      const double du = field.u[k] - truth.x(), dv = field.v[k] - truth.y();
      sum2 += du * du + dv * dv;
      su += du;
      sv += dv;
      e.max_abs = std::max(e.max_abs, std::hypot(du, dv));
      out += std::hypot(du, dv) > 0.5;
      ++n;
    }
  }
  e.rms = std::sqrt(sum2 / n);
  e.bias_u = su / n;
  e.bias_v = sv / n;
  e.outliers = static_cast<double>(out) / n;
  return e;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string mode = argc > 1 ? argv[1] : "sweep";
  const int size = argc > 2 ? std::atoi(argv[2]) : 256;
  piv::PivOptions options;
  if (argc > 3) options.interpolation = static_cast<piv::Interpolation>(std::atoi(argv[3]));
  if (argc > 4) options.passes.back().iterations = std::atoi(argv[4]);
  if (std::getenv("NOSMOOTH")) options.smooth_predictor = false;
  if (std::getenv("P1IT")) options.passes.front().iterations = std::atoi(std::getenv("P1IT"));
  if (std::getenv("FINAL32")) options.passes = {{64, 0.5, 2}, {32, 0.5, 6}};
  synth::ParticleImageOptions image;
  image.width = image.height = size;
  if (argc > 5) image.diameter_px = std::atof(argv[5]);
  if (argc > 6) options.subpixel = static_cast<piv::Subpixel>(std::atoi(argv[6]));
  if (mode == "sweep") {
    double sum2 = 0;
    int n = 0;
    double max_bias = 0;
    for (int s = 0; s <= 20; ++s) {
      const double shift = 0.1 * s;
      // Diagonal shift: both components swept.
      const auto flow = synth::AnalyticFlow::Uniform(shift, 0.5 * shift);
      image.seed = 100 + s;
      const auto pair = synth::RenderParticlePair(image, flow);
      piv::PivSummary summary;
      const auto t0 = std::chrono::steady_clock::now();
      const auto field = piv::ProcessPair(pair.a, pair.b, options, {}, &summary);
      const double seconds =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      const Error e = Measure(field, flow, size, size, 16);
      std::printf("shift %.1f: rms %.4f bias (%.4f, %.4f) max %.3f  it %d  %.3f s\n", shift, e.rms,
                  e.bias_u, e.bias_v, e.max_abs, summary.passes.back().iterations, seconds);
      sum2 += e.rms * e.rms;
      ++n;
      max_bias = std::max({max_bias, std::abs(e.bias_u), std::abs(e.bias_v)});
    }
    std::printf("overall rms %.4f  max |bias| %.4f\n", std::sqrt(sum2 / n), max_bias);
  }
  if (mode == "table") {
    struct Preset {
      const char* name;
      std::vector<piv::PassOptions> passes;
      piv::Interpolation interpolation;
      piv::Subpixel subpixel;
    };
    using I = piv::Interpolation;
    using S = piv::Subpixel;
    const std::vector<Preset> presets = {
        {"default: 32/50%x1, 16/0%x<=3", {{32, 0.5, 1}, {16, 0.0, 3}}, I::kBspline5, S::kGaussian},
        {"32/50%x1, 16/0%x2", {{32, 0.5, 1}, {16, 0.0, 2}}, I::kBspline5, S::kGaussian},
        {"32/50%x1, 16/0%x2", {{32, 0.5, 1}, {16, 0.0, 2}}, I::kBspline3, S::kGaussian},
        {"32/50%x1, 16/0%x1", {{32, 0.5, 1}, {16, 0.0, 1}}, I::kBspline3, S::kGaussian},
        {"32/50%x1, 16/0%x2", {{32, 0.5, 1}, {16, 0.0, 2}}, I::kBilinear, S::kGaussian},
        {"32/50%x1, 16/0%x<=3", {{32, 0.5, 1}, {16, 0.0, 3}}, I::kBspline5, S::kParabolic},
        {"32/50%x1, 16/0%x<=3", {{32, 0.5, 1}, {16, 0.0, 3}}, I::kBspline5, S::kCentroid},
        {"64/50%x1, 32/50%x1, 16/50%x<=3",
         {{64, 0.5, 1}, {32, 0.5, 1}, {16, 0.5, 3}},
         I::kBspline5,
         S::kGaussian},
        {"one pass 16/0% (no deformation)", {{16, 0.0, 1}}, I::kBspline5, S::kGaussian},
        {"one pass 32/50% (no deformation)", {{32, 0.5, 1}}, I::kBspline5, S::kGaussian},
    };
    std::printf(
        "| passes | interpolation | sub-pixel | tracers RMS px | tracers max bias px | granular "
        "RMS "
        "px | CPU s per MPx pair | wall s per MPx pair |\n|---|---|---|---|---|---|---|---|\n");
    for (const Preset& preset : presets) {
      piv::PivOptions o;
      o.passes = preset.passes;
      o.interpolation = preset.interpolation;
      o.subpixel = preset.subpixel;
      double cpu = 0.0, wall = 0.0, pixels = 0.0, sum2 = 0.0, max_bias = 0.0, g2 = 0.0;
      int n = 0, gn = 0;
      auto timed = [&](const synth::ImagePair& pair) {
        const double c0 = static_cast<double>(std::clock()) / CLOCKS_PER_SEC;
        const auto t0 = std::chrono::steady_clock::now();
        piv::PivField field = piv::ProcessPair(pair.a, pair.b, o);
        wall += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        cpu += static_cast<double>(std::clock()) / CLOCKS_PER_SEC - c0;
        pixels += static_cast<double>(pair.a.total());
        return field;
      };
      for (int step = 0; step <= 8; ++step) {
        const double shift = 0.25 * step;
        const auto flow = synth::AnalyticFlow::Uniform(shift, -0.6 * shift);
        image.seed = 300 + step;
        const Error e =
            Measure(timed(synth::RenderParticlePair(image, flow)), flow, size, size, 16);
        sum2 += e.rms * e.rms;
        ++n;
        max_bias = std::max({max_bias, std::abs(e.bias_u), std::abs(e.bias_v)});
      }
      synth::GranularSurfaceOptions g;
      g.width = g.height = size;
      for (const auto& flow :
           {synth::AnalyticFlow::Uniform(2.3, -1.1), synth::AnalyticFlow::Uniform(0.4, 0.3)}) {
        g.seed = 7 + gn;
        const Error e =
            Measure(timed(synth::RenderGranularSurfacePair(g, flow)), flow, size, size, 16);
        g2 += e.rms * e.rms;
        ++gn;
      }
      std::printf("| %s | %s | %s | %.4f | %.4f | %.4f | %.3f | %.3f |\n", preset.name,
                  std::string(EnumToString(piv::kInterpolationNames, preset.interpolation)).c_str(),
                  std::string(EnumToString(piv::kSubpixelNames, preset.subpixel)).c_str(),
                  std::sqrt(sum2 / n), max_bias, std::sqrt(g2 / gn), cpu / pixels * 1e6,
                  wall / pixels * 1e6);
      std::fflush(stdout);
    }
  }
  if (mode == "granular") {
    synth::GranularSurfaceOptions g;
    g.width = g.height = size;
    for (const auto& flow :
         {synth::AnalyticFlow::Uniform(2.3, -1.1), synth::AnalyticFlow::Uniform(0.4, 0.3),
          synth::AnalyticFlow::LambOseen(0.5 * (size - 1), 0.5 * (size - 1), 4, 40),
          synth::AnalyticFlow::Shear(0.05, 0.5 * (size - 1))}) {
      for (int seed = 1; seed <= 2; ++seed) {
        g.seed = seed;
        const auto pair = synth::RenderGranularSurfacePair(g, flow);
        piv::PivSummary summary;
        const auto field = piv::ProcessPair(pair.a, pair.b, options, {}, &summary);
        const Error e = Measure(field, flow, size, size, 16);
        std::printf("granular kind %d seed %d: rms %.4f bias (%.4f, %.4f) max %.3f outliers %.4f\n",
                    static_cast<int>(flow.kind), seed, e.rms, e.bias_u, e.bias_v, e.max_abs,
                    e.outliers);
      }
    }
  }
  if (mode == "cases") {
    struct Case {
      const char* name;
      synth::AnalyticFlow flow;
      double noise, loss;
    };
    const double c = 0.5 * (size - 1);
    const std::vector<Case> cases = {
        {"vortex", synth::AnalyticFlow::LambOseen(c, c, 4.0, 40.0), 0, 0},
        {"shear", synth::AnalyticFlow::Shear(0.05, c), 0, 0},
        {"noise", synth::AnalyticFlow::Uniform(1.3, -0.7), 0.05, 0.2},
        {"noiseonly", synth::AnalyticFlow::Uniform(1.3, -0.7), 0.05, 0.0},
        {"lossonly", synth::AnalyticFlow::Uniform(1.3, -0.7), 0.0, 0.2},
        {"shift8", synth::AnalyticFlow::Uniform(8.0, 0.0), 0, 0},
        {"shift8diag", synth::AnalyticFlow::Uniform(8.0, -8.0), 0, 0},
        {"sinus", synth::AnalyticFlow::Sinusoid(2.0, 128.0), 0, 0},
    };
    for (const Case& cs : cases) {
      for (int seed = 1; seed <= 3; ++seed) {
        auto im = image;
        im.seed = seed;
        im.noise_std = cs.noise;
        im.out_of_plane_loss = cs.loss;
        if (std::getenv("GAUSS_SHEET")) im.sheet = synth::SheetProfile::kGaussian;
        if (cs.noise > 0) im.background = 0.1;
        const auto pair = synth::RenderParticlePair(im, cs.flow);
        piv::PivSummary summary;
        const auto field = piv::ProcessPair(pair.a, pair.b, options, {}, &summary);
        const Error e = Measure(field, cs.flow, size, size, 16);
        std::printf("%-10s seed %d: rms %.4f bias (%.4f, %.4f) max %.3f outliers %.4f it %d\n",
                    cs.name, seed, e.rms, e.bias_u, e.bias_v, e.max_abs, e.outliers,
                    summary.passes.back().iterations);
      }
    }
  }
  return 0;
}
