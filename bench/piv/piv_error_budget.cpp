// Error budget on Gaussian-sheet particle images (issue 13): the same cases with one stage of the
// processing switched off or made exact at a time.
//
//   piv_error_budget                 # every variant, Gaussian sheet
//   piv_error_budget top_hat         # the same on top-hat images
//   piv_error_budget gaussian 3      # 3 seeds per shift (default 2)
//
// Cases (256x256, d = 2.5 px, 0.05 ppp, 8-bit, brightest particle at 80 % of full scale): the
// sweep u = s, v = -0.6 s for s = 0, 0.25 .. 2 px; small shifts (0, 0.05), (0, 0.11), (0.1, 0.2);
// the large shift (7.6, -3.2). Errors over nodes one final window from the border.
//
// Oracles (rows marked "oracle"): the final 16 px windows correlated once on images deformed by
// the exact (uniform) displacement, i.e. a perfect predictor, leaving only the interpolation of
// the deformed images, quantisation and the peak fit.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <string>
#include <vector>

#include "chutelab/piv/correlation.h"
#include "chutelab/piv/interpolation.h"
#include "chutelab/piv/piv.h"
#include "chutelab/synth/particle_images.h"

namespace {

using namespace chutelab;

constexpr int kSize = 256;
constexpr int kBorder = 16;

struct Sums {
  double sum2 = 0, su = 0, sv = 0, max_abs = 0;
  int n = 0, outliers = 0;
  void Add(double du, double dv) {
    sum2 += du * du + dv * dv;
    su += du;
    sv += dv;
    max_abs = std::max(max_abs, std::hypot(du, dv));
    outliers += std::hypot(du, dv) > 0.5;
    ++n;
  }
  double Rms() const { return n ? std::sqrt(sum2 / n) : 0.0; }
  double MaxBias() const { return n ? std::max(std::abs(su), std::abs(sv)) / n : 0.0; }
};

bool Inside(double x, double y) {
  return x >= kBorder && y >= kBorder && x <= kSize - 1 - kBorder && y <= kSize - 1 - kBorder;
}

void AddField(const piv::PivField& field, const synth::AnalyticFlow& flow, Sums* s) {
  for (int j = 0; j < field.ny; ++j) {
    for (int i = 0; i < field.nx; ++i) {
      if (!Inside(field.x[i], field.y[j])) continue;
      const auto truth = flow.Displacement(field.x[i], field.y[j]);
      const std::size_t k = field.Index(i, j);
      s->Add(field.u[k] - truth.x(), field.v[k] - truth.y());
    }
  }
}

// One correlation of 16 px windows (no overlap) on the pair deformed by the exact uniform
// displacement (u, v).
void AddOracle(const synth::ImagePair& pair, double u, double v, piv::Interpolation method,
               piv::Subpixel subpixel, Sums* s) {
  cv::Mat fa, fb;
  pair.a.convertTo(fa, CV_32FC1);
  pair.b.convertTo(fb, CV_32FC1);
  const piv::InterpolatedImage ia(fa, method), ib(fb, method);
  cv::Mat du(kSize, kSize, CV_32FC1, cv::Scalar(u)), dv(kSize, kSize, CV_32FC1, cv::Scalar(v));
  cv::Mat da, db;
  piv::DeformPair(ia, ib, du, dv, 0, kSize, &da, &db);
  constexpr int w = 16;
  piv::CorrelationWorkspace workspace(w);
  for (int y = 0; y + w <= kSize; y += w) {
    for (int x = 0; x + w <= kSize; x += w) {
      const double cx = x + 0.5 * (w - 1), cy = y + 0.5 * (w - 1);
      if (!Inside(cx, cy)) continue;
      std::vector<float> weights(w * w, 1.0f);
      bool partial = false;
      for (int r = 0; r < w; ++r) {
        for (int c = 0; c < w; ++c) {
          const float a = da.at<float>(y + r, x + c), b = db.at<float>(y + r, x + c);
          const bool ok = !std::isnan(a);
          workspace.window_a()[r * w + c] = ok ? a : 0.0f;
          workspace.window_b()[r * w + c] = ok ? b : 0.0f;
          weights[r * w + c] = ok ? 1.0f : 0.0f;
          partial = partial || !ok;
        }
      }
      if (!workspace.Correlate(false, partial ? weights.data() : nullptr)) continue;
      const piv::Peak peak = piv::FindPeak(workspace.plane(), w, subpixel);
      s->Add(peak.dx, peak.dy);
    }
  }
}

struct Variant {
  std::string name;
  std::function<void(synth::ParticleImageOptions*, piv::PivOptions*)> apply;
};

}  // namespace

int main(int argc, char** argv) {
  const std::string sheet = argc > 1 ? argv[1] : "gaussian";
  const int seeds = argc > 2 ? std::atoi(argv[2]) : 2;
  const std::string only = argc > 3 ? argv[3] : "";  // run the variants whose name has this
  using I = piv::Interpolation;
  using S = piv::Subpixel;
  const std::vector<Variant> variants = {
      {"default", [](auto*, auto*) {}},
      {"16-bit images (no quantisation)", [](auto* im, auto*) { im->bit_depth = 16; }},
      {"normalised correlation", [](auto*, auto* o) { o->normalised = true; }},
      {"parabolic peak fit", [](auto*, auto* o) { o->subpixel = S::kParabolic; }},
      {"no validation", [](auto*, auto* o) { o->validation.median_test = false; }},
      {"no predictor smoothing", [](auto*, auto* o) { o->smooth_predictor = false; }},
      {"last pass x6, tolerance 0",
       [](auto*, auto* o) {
         o->passes.back().iterations = 6;
         o->tolerance_px = 0;
       }},
      {"bspline3", [](auto*, auto* o) { o->interpolation = I::kBspline3; }},
      {"bspline5", [](auto*, auto* o) { o->interpolation = I::kBspline5; }},
      {"bspline7", [](auto*, auto* o) { o->interpolation = I::kBspline7; }},
      {"d = 3.5 px", [](auto* im, auto*) { im->diameter_px = 3.5; }},
  };
  struct Case {
    double u, v;
    int kind;  // 0 sweep, 1 small, 2 large
  };
  std::vector<Case> cases;
  for (int k = 0; k <= 8; ++k) cases.push_back({0.25 * k, -0.15 * k, 0});
  cases.push_back({0.0, 0.05, 1});
  cases.push_back({0.0, 0.11, 1});
  cases.push_back({0.1, 0.2, 1});
  cases.push_back({7.6, -3.2, 2});
  std::printf("sheet %s, %d seed(s) per case\n", sheet.c_str(), seeds);
  std::printf(
      "| variant | sweep RMS | sweep max bias | small RMS | (7.6,-3.2) RMS | outliers | oracle "
      "sweep RMS | oracle max bias |\n|---|---|---|---|---|---|---|---|\n");
  for (const Variant& variant : variants) {
    if (variant.name.find(only) == std::string::npos) continue;
    Sums sweep, small, large, oracle;
    double max_bias = 0, oracle_bias = 0;
    for (const Case& c : cases) {
      Sums one, one_oracle;
      for (int seed = 1; seed <= seeds; ++seed) {
        synth::ParticleImageOptions image;
        image.sheet =
            sheet == "top_hat" ? synth::SheetProfile::kTopHat : synth::SheetProfile::kGaussian;
        image.peak_intensity = image.sheet == synth::SheetProfile::kGaussian ? 0.8 : 0.7;
        image.seed = 1000 * seed + static_cast<std::uint64_t>(&c - cases.data());
        piv::PivOptions options;
        variant.apply(&image, &options);
        const auto flow = synth::AnalyticFlow::Uniform(c.u, c.v);
        const auto pair = synth::RenderParticlePair(image, flow);
        const auto field = piv::ProcessPair(pair.a, pair.b, options);
        Sums* target = c.kind == 0 ? &sweep : c.kind == 1 ? &small : &large;
        AddField(field, flow, target);
        AddField(field, flow, &one);
        if (c.kind == 0) {
          AddOracle(pair, c.u, c.v, options.interpolation, options.subpixel, &oracle);
          AddOracle(pair, c.u, c.v, options.interpolation, options.subpixel, &one_oracle);
        }
      }
      if (c.kind == 0) {
        max_bias = std::max(max_bias, one.MaxBias());
        oracle_bias = std::max(oracle_bias, one_oracle.MaxBias());
      }
      if (std::getenv("VERBOSE")) {
        std::printf("  (%.2f, %.2f): rms %.4f bias (%.4f, %.4f) max %.3f\n", c.u, c.v, one.Rms(),
                    one.su / one.n, one.sv / one.n, one.max_abs);
      }
    }
    std::printf("| %s | %.4f | %.4f | %.4f | %.4f | %d | %.4f | %.4f |\n", variant.name.c_str(),
                sweep.Rms(), max_bias, small.Rms(), large.Rms(), large.outliers, oracle.Rms(),
                oracle_bias);
    std::fflush(stdout);
  }
  return 0;
}
