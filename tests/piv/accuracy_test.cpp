// Accuracy against synthetic truth (issue 3's bounds). 256x256 images; errors exclude a border
// of one final window (16 px).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <iterator>

#include "chutelab/piv/piv.h"
#include "chutelab/synth/particle_images.h"
#include "piv_test_util.h"

namespace chutelab::piv {
namespace {

using testing::ErrorAgainst;
using testing::FieldError;

constexpr int kSize = 256;
constexpr double kBorder = 16.0;
constexpr double kCentre = 0.5 * (kSize - 1);

FieldError Measure(const synth::ParticleImageOptions& image, const synth::AnalyticFlow& flow,
                   const PivOptions& options = {}) {
  const synth::ImagePair pair = synth::RenderParticlePair(image, flow);
  const PivField field = ProcessPair(pair.a, pair.b, options);
  return ErrorAgainst(field, flow, kSize, kSize, kBorder);
}

// Ideal tracers: d = 2.5 px, 0.05 ppp, no noise, the paper scheme; shifts 0-2 px in 0.1 px
// steps along a diagonal (u = s, v = -0.6 s), so both components sweep their sub-pixel range.
TEST(AccuracyTest, IdealTracerSweepRmsAndBiasBelowHundredthPixel) {
  synth::ParticleImageOptions image;
  double sum2 = 0.0, max_bias = 0.0;
  int count = 0;
  for (int step = 0; step <= 20; ++step) {
    const double s = 0.1 * step;
    image.seed = 1000 + step;
    const FieldError e = Measure(image, synth::AnalyticFlow::Uniform(s, -0.6 * s));
    sum2 += e.rms * e.rms * e.nodes;
    count += e.nodes;
    max_bias = std::max({max_bias, std::abs(e.bias_u), std::abs(e.bias_v)});
    EXPECT_LE(std::abs(e.bias_u), 0.01) << "shift " << s;
    EXPECT_LE(std::abs(e.bias_v), 0.01) << "shift " << s;
  }
  const double rms = std::sqrt(sum2 / count);
  RecordProperty("rms_px", std::to_string(rms));
  RecordProperty("max_bias_px", std::to_string(max_bias));
  EXPECT_LE(rms, 0.01);
  EXPECT_LE(max_bias, 0.01);
}

// Issue 13: a Gaussian light sheet, as real recordings have it. Each particle's peak is
// exp(-2 z^2) of the brightest (80 % of full scale) for z uniform in [-1, 1]: peaks spread over
// 0.13-1, 40 % of the particles below half the brightest; d = 2.5 px, 0.05 ppp, 8-bit.
synth::ParticleImageOptions GaussianSheet(std::uint64_t seed) {
  synth::ParticleImageOptions image;
  image.sheet = synth::SheetProfile::kGaussian;
  image.peak_intensity = 0.8;
  image.seed = seed;
  return image;
}

// Shifts 0-2 px in 0.25 px steps, u = s, v = -0.6 s. Measured (septic B-spline deformation):
// RMS 0.0074 px, max |bias| 0.0023 px over 2 seeds (quintic: 0.0087 and 0.0053 px).
TEST(AccuracyTest, GaussianSheetSweepRmsAndEveryBias) {
  double sum2 = 0.0, max_bias = 0.0;
  int count = 0;
  for (int k = 0; k <= 8; ++k) {
    const double s = 0.25 * k;
    const FieldError e =
        Measure(GaussianSheet(2000 + k), synth::AnalyticFlow::Uniform(s, -0.6 * s));
    sum2 += e.rms * e.rms * e.nodes;
    count += e.nodes;
    const double bias = std::max(std::abs(e.bias_u), std::abs(e.bias_v));
    max_bias = std::max(max_bias, bias);
    EXPECT_LE(bias, 0.005) << "shift (" << s << ", " << -0.6 * s << "): bias (" << e.bias_u << ", "
                           << e.bias_v << ") px";
  }
  const double rms = std::sqrt(sum2 / count);
  RecordProperty("rms_px", std::to_string(rms));
  RecordProperty("max_bias_px", std::to_string(max_bias));
  EXPECT_LE(rms, 0.012) << "measured " << rms << " px";
}

// Shifts below 0.25 px, where peak locking would show. Measured RMS 0.0037 px over 2 seeds.
TEST(AccuracyTest, GaussianSheetShiftsBelowQuarterPixel) {
  double sum2 = 0.0;
  int count = 0;
  const double shifts[][2] = {{0.0, 0.0}, {0.0, 0.05}, {0.0, 0.11}, {0.1, 0.2}, {0.15, -0.09}};
  for (std::size_t k = 0; k < std::size(shifts); ++k) {
    const FieldError e =
        Measure(GaussianSheet(2100 + k), synth::AnalyticFlow::Uniform(shifts[k][0], shifts[k][1]));
    sum2 += e.rms * e.rms * e.nodes;
    count += e.nodes;
  }
  const double rms = std::sqrt(sum2 / count);
  RecordProperty("rms_px", std::to_string(rms));
  EXPECT_LE(rms, 0.006) << "measured " << rms << " px";
}

// A large shift, (7.6, -3.2) px: a quarter of the first window. Measured RMS 0.0092 px.
TEST(AccuracyTest, GaussianSheetLargeShiftWithoutOutliers) {
  double sum2 = 0.0;
  int count = 0;
  for (std::uint64_t seed = 2200; seed < 2202; ++seed) {
    const FieldError e = Measure(GaussianSheet(seed), synth::AnalyticFlow::Uniform(7.6, -3.2));
    sum2 += e.rms * e.rms * e.nodes;
    count += e.nodes;
    EXPECT_EQ(e.outlier_fraction, 0.0) << "seed " << seed << ": max error " << e.max_error;
  }
  const double rms = std::sqrt(sum2 / count);
  RecordProperty("rms_px", std::to_string(rms));
  EXPECT_LE(rms, 0.015) << "measured " << rms << " px";
}

TEST(AccuracyTest, LambOseenVortex) {
  synth::ParticleImageOptions image;
  image.seed = 7;
  const FieldError e = Measure(image, synth::AnalyticFlow::LambOseen(kCentre, kCentre, 4.0, 40.0));
  EXPECT_LE(e.rms, 0.05);
}

TEST(AccuracyTest, LinearShear) {
  synth::ParticleImageOptions image;
  image.seed = 8;
  const FieldError e = Measure(image, synth::AnalyticFlow::Shear(0.05, kCentre));
  EXPECT_LE(e.rms, 0.03);
}

TEST(AccuracyTest, UniformEightPixelShiftDefaultScheme) {
  synth::ParticleImageOptions image;
  image.seed = 9;
  const FieldError e = Measure(image, synth::AnalyticFlow::Uniform(8.0, 0.0));
  EXPECT_LE(e.rms, 0.02);
  EXPECT_EQ(e.outlier_fraction, 0.0);
  image.seed = 10;
  const FieldError diagonal = Measure(image, synth::AnalyticFlow::Uniform(-8.0, 8.0));
  EXPECT_LE(diagonal.rms, 0.02);
  EXPECT_EQ(diagonal.outlier_fraction, 0.0);
}

// Densely packed shaded 6 px beads with highlights (the chute's surface), uniform shift.
// Measured 0.010-0.011 px RMS over seeds (0.015 px at a 0.5 px shift); bound 0.03 px.
TEST(AccuracyTest, GranularSurfaceSixPixelBeads) {
  synth::GranularSurfaceOptions options;
  options.seed = 12;
  const auto flow = synth::AnalyticFlow::Uniform(2.3, -1.1);
  const synth::ImagePair pair = synth::RenderGranularSurfacePair(options, flow);
  const PivField field = ProcessPair(pair.a, pair.b, PivOptions{});
  const FieldError e = ErrorAgainst(field, flow, kSize, kSize, kBorder);
  RecordProperty("rms_px", std::to_string(e.rms));
  EXPECT_LE(e.rms, 0.03);
  EXPECT_EQ(e.outlier_fraction, 0.0);
}

// Turbulence that the 16 px grid under-resolves (about four nodes a wavelength at the spectrum's
// peak; the displacement changes by 2-4 px across a final window): the plain median test took a
// fifth of the correct vectors for outliers and the replacement missed them by 1-1.7 px; the
// gradient-aware test keeps them. Scored, as such sets are, against the flow averaged over each
// final window.
TEST(AccuracyTest, TurbulenceTheGridUnderResolvesKeepsItsCorrectVectors) {
  for (const double gradient : {0.15, 0.25}) {
    for (const std::uint64_t seed : {31, 32}) {
      synth::ParticleImageOptions image;
      image.density_ppp = 0.08;
      image.diameter_spread = 0.25;
      image.sheet = synth::SheetProfile::kGaussian;
      image.seed = seed;
      const auto flow = synth::AnalyticFlow::Turbulent(2.0, gradient, seed);
      const synth::ImagePair pair = synth::RenderParticlePair(image, flow);
      PivOptions plain;
      plain.validation.gradient_aware = false;
      const FieldError aware =
          ErrorAgainst(ProcessPair(pair.a, pair.b, PivOptions{}), flow, kSize, kSize, kBorder, 16);
      const FieldError before =
          ErrorAgainst(ProcessPair(pair.a, pair.b, plain), flow, kSize, kSize, kBorder, 16);
      // Measured: 0.161-0.170 px and none off by more than 1 px at 0.15 px/px, 0.306-0.311 px
      // and 1-3 of 196 at 0.25 (plain test: 0.36-0.40 px, 7-10; 0.65-0.72 px, 22-29).
      SCOPED_TRACE(::testing::Message() << "gradient " << gradient << ", seed " << seed);
      EXPECT_LE(aware.rms, gradient < 0.2 ? 0.2 : 0.36);
      EXPECT_LE(aware.beyond_1px, (gradient < 0.2 ? 0.01 : 0.02) * aware.nodes);
      EXPECT_LE(aware.rms, 0.6 * before.rms) << "plain median test: " << before.rms << " px";
    }
  }
}

// 5 % Gaussian noise (of the particle peak intensity) and 20 % out-of-plane loss.
TEST(AccuracyTest, NoiseAndOutOfPlaneLoss) {
  synth::ParticleImageOptions image;
  image.seed = 11;
  image.noise_std = 0.05;
  image.background = 0.1;
  image.out_of_plane_loss = 0.2;
  const FieldError e = Measure(image, synth::AnalyticFlow::Uniform(1.3, -0.7));
  RecordProperty("rms_px", std::to_string(e.rms));
  EXPECT_LE(e.outlier_fraction, 0.005);
  // Issue 3 asked for 0.05 px, which is out of physical reach for this scheme and density: with
  // 16 px windows at 0.05 ppp (about 13 particles, 2.6 of them unpaired) the unpaired particles
  // alone give about 0.1 px (0.10-0.11 px with loss and no noise; 0.035 px with noise and no
  // loss), 32 px final windows still give 0.07 px, and even a perfect predictor leaves 0.104 px
  // (NoiseAndLossErrorRemainsWithAPerfectPredictor, which asserts that floor). So the bound here
  // is the measured level (0.11-0.12 px over seeds); openpiv-python on the same kind of images:
  // NoiseAndLossMoreAccurateThanOpenpivPythonOnTheSameImages.
  EXPECT_LE(e.rms, 0.13) << "outliers " << e.outlier_fraction;
}

// Why the bound above is out of reach: the same particle images with zero displacement are what
// a perfect predictor would deform the pair into, so one correlation of the final 16 px windows on
// them gives the error that no iteration scheme can remove. With 20 % unpaired particles the
// cross-terms of the correlation are no longer symmetric about the peak, and that alone exceeds
// the 0.05 px.
TEST(AccuracyTest, NoiseAndLossErrorRemainsWithAPerfectPredictor) {
  PivOptions oracle;
  oracle.passes = {{16, 0.0, 1}};
  oracle.initial_search = false;
  double sum2 = 0;
  int nodes = 0;
  for (int seed = 11; seed < 14; ++seed) {
    synth::ParticleImageOptions image;
    image.seed = seed;
    image.noise_std = 0.05;
    image.background = 0.1;
    image.out_of_plane_loss = 0.2;
    const FieldError e = Measure(image, synth::AnalyticFlow::Uniform(0, 0), oracle);
    sum2 += e.rms * e.rms * e.nodes;
    nodes += e.nodes;
  }
  const double rms = std::sqrt(sum2 / nodes);
  RecordProperty("perfect_predictor_rms_px", std::to_string(rms));
  std::printf("16 px windows on perfectly deformed images, 5 %% noise + 20 %% loss: RMS %.4f px\n",
              rms);
  EXPECT_GT(rms, 0.05);
}

// The two noise rows of bench/piv/piv_side_by_side.cpp (the same seeds, so the same images):
// chutelab must be more accurate than openpiv-python's windef (32/16 px then 16/0 px) measured on
// these very images, 3 pairs each: 0.1199 px RMS on the first, 0.1798 px RMS with 5 vectors off
// by more than 0.5 px on the second. Before the predictor replacement and freeze_within_noise
// chutelab gave 0.1238 px and 0.2283 px (21 vectors off by more than 0.5 px).
struct PooledError {
  double rms = 0.0;
  int outliers = 0;
};
PooledError Pooled(const synth::ParticleImageOptions& base, const synth::AnalyticFlow& flow,
                   int first_seed) {
  double sum2 = 0.0;
  int nodes = 0, outliers = 0;
  for (int seed = first_seed; seed < first_seed + 3; ++seed) {
    synth::ParticleImageOptions image = base;
    image.seed = seed;
    const FieldError e = Measure(image, flow);
    sum2 += e.rms * e.rms * e.nodes;
    nodes += e.nodes;
    outliers += static_cast<int>(std::lround(e.outlier_fraction * e.nodes));
  }
  return {std::sqrt(sum2 / nodes), outliers};
}

// Later iterations of the last pass fed the noise back through the deformation (one iteration
// 0.1151 px, three 0.1238 px); now vectors whose update is within the noise keep their value.
TEST(AccuracyTest, NoiseAndLossMoreAccurateThanOpenpivPythonOnTheSameImages) {
  synth::ParticleImageOptions image;
  image.noise_std = 0.05;
  image.background = 0.1;
  image.out_of_plane_loss = 0.2;
  const PooledError e = Pooled(image, synth::AnalyticFlow::Uniform(1.3, -0.7), 1001);
  RecordProperty("rms_px", std::to_string(e.rms));
  EXPECT_LT(e.rms, 0.1199) << "measured " << e.rms << " px";
  EXPECT_EQ(e.outliers, 0);
}

// The median test rejects correct vectors at the crests of a sine (the neighbours' median is a
// second difference, 0.38 px, away); replaced by the mean of their neighbours they stayed about
// 0.3 px off. Now the predictor's curvature is added to that mean.
TEST(AccuracyTest, NoisySineCrestsMoreAccurateThanOpenpivPythonOnTheSameImages) {
  synth::ParticleImageOptions image;
  image.sheet = synth::SheetProfile::kGaussian;
  image.peak_intensity = 0.8;
  image.diameter_px = 2.8;
  image.noise_std = 0.05;
  image.out_of_plane_loss = 0.25;
  const PooledError e = Pooled(image, synth::AnalyticFlow::Sinusoid(2.0, 160.0), 1101);
  RecordProperty("rms_px", std::to_string(e.rms));
  EXPECT_LT(e.rms, 0.1798) << "measured " << e.rms << " px";
  EXPECT_LE(e.outliers, 5);
}

}  // namespace
}  // namespace chutelab::piv
