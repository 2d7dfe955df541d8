#include "chutelab/piv/correlation.h"

#include <gtest/gtest.h>
#include <omp.h>

#include <cmath>
#include <vector>

#include "chutelab/piv/piv.h"
#include "chutelab/synth/particle_images.h"

namespace chutelab::piv {
namespace {

// A circular plane holding a Gaussian peak at (x0, y0) (shift coordinates).
std::vector<float> GaussianPlane(int size, double x0, double y0, double sigma, double offset = 0) {
  std::vector<float> plane(static_cast<std::size_t>(size) * size);
  for (int r = 0; r < size; ++r) {
    for (int c = 0; c < size; ++c) {
      const int sx = c < size / 2 ? c : c - size, sy = r < size / 2 ? r : r - size;
      const double d2 = (sx - x0) * (sx - x0) + (sy - y0) * (sy - y0);
      plane[static_cast<std::size_t>(r) * size + c] =
          static_cast<float>(std::exp(-d2 / (2 * sigma * sigma)) + offset);
    }
  }
  return plane;
}

TEST(FindPeakTest, GaussianFitIsExactForAGaussianPeak) {
  for (double x0 : {-3.3, 0.0, 0.25, 2.49, 5.7}) {
    const double y0 = -0.4 * x0 + 0.1;
    const auto plane = GaussianPlane(32, x0, y0, 1.2);
    const Peak peak = FindPeak(plane.data(), 32, Subpixel::kGaussian);
    EXPECT_EQ(peak.status, PeakStatus::kOk);
    EXPECT_NEAR(peak.dx, x0, 1e-4);
    EXPECT_NEAR(peak.dy, y0, 1e-4);
  }
}

TEST(FindPeakTest, PeakAcrossTheWrapIsFoundWithItsSign) {
  const auto plane = GaussianPlane(16, -0.3, -7.2, 1.0);
  const Peak peak = FindPeak(plane.data(), 16, Subpixel::kGaussian);
  EXPECT_NEAR(peak.dx, -0.3, 1e-4);
  EXPECT_NEAR(peak.dy, -7.2, 1e-4);
}

TEST(FindPeakTest, NonPositiveNeighbourFallsBackToParabolic) {
  // A peak on a negative background: the Gaussian's logarithm is undefined.
  std::vector<float> plane(16 * 16, -1.0f);
  plane[0] = 1.0f;        // (0, 0)
  plane[1] = 0.5f;        // (1, 0)
  plane[15] = -0.2f;      // (-1, 0): <= 0
  plane[16] = 0.3f;       // (0, 1)
  plane[15 * 16] = 0.3f;  // (0, -1)
  const Peak peak = FindPeak(plane.data(), 16, Subpixel::kGaussian);
  EXPECT_EQ(peak.status, PeakStatus::kFallback);
  // Parabola through (-1, -0.2), (0, 1), (1, 0.5): vertex at 0.7 / (2 * 1.7).
  EXPECT_NEAR(peak.dx, 0.7 / 3.4, 1e-6);
  EXPECT_NEAR(peak.dy, 0.0, 1e-6);
  EXPECT_TRUE(std::isfinite(peak.peak_ratio));
}

TEST(FindPeakTest, PeakRatioComparesTheTwoHighestPeaks) {
  auto plane = GaussianPlane(32, 2.0, 1.0, 1.0);
  const auto second = GaussianPlane(32, -8.0, 6.0, 1.0);
  for (std::size_t k = 0; k < plane.size(); ++k) plane[k] += 0.5f * second[k];
  const Peak peak = FindPeak(plane.data(), 32, Subpixel::kGaussian);
  EXPECT_NEAR(peak.peak_ratio, 2.0, 1e-3);
}

TEST(FindPeakTest, FlatPlaneHasNoPeak) {
  std::vector<float> plane(16 * 16, 0.0f);
  EXPECT_EQ(FindPeak(plane.data(), 16, Subpixel::kGaussian).status, PeakStatus::kNoTexture);
}

TEST(CorrelationWorkspaceTest, RecoversAnIntegerCircularShift) {
  CorrelationWorkspace workspace(32);
  std::vector<float> pattern(32 * 32);
  for (std::size_t k = 0; k < pattern.size(); ++k) {
    pattern[k] = static_cast<float>((k * 2654435761u) % 1000) / 1000.0f;
  }
  for (int r = 0; r < 32; ++r) {
    for (int c = 0; c < 32; ++c) {
      workspace.window_a()[r * 32 + c] = pattern[r * 32 + c];
      // b(x) = a(x - d), d = (3, -5)
      workspace.window_b()[r * 32 + c] = pattern[((r + 5) % 32) * 32 + (c + 29) % 32];
    }
  }
  ASSERT_TRUE(workspace.Correlate(/*normalised=*/true));
  const Peak peak = FindPeak(workspace.plane(), 32, Subpixel::kGaussian);
  EXPECT_NEAR(peak.dx, 3.0, 1e-3);
  EXPECT_NEAR(peak.dy, -5.0, 1e-3);
  // Normalised: an exact circular shift correlates perfectly.
  EXPECT_NEAR(workspace.plane()[(32 - 5) * 32 + 3], 1.0, 1e-4);
}

TEST(CorrelationWorkspaceTest, UniformWindowHasNoTexture) {
  CorrelationWorkspace workspace(16);
  std::fill(workspace.window_a(), workspace.window_a() + 256, 7.0f);
  std::fill(workspace.window_b(), workspace.window_b() + 256, 7.0f);
  EXPECT_FALSE(workspace.Correlate(false));
}

TEST(ThreadsTest, ResultIsIdenticalForAnyThreadCount) {
  synth::ParticleImageOptions image;
  const auto flow = synth::AnalyticFlow::LambOseen(128, 128, 4, 40);
  const auto pair = synth::RenderParticlePair(image, flow);
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  const PivField one = ProcessPair(pair.a, pair.b, PivOptions{});
  omp_set_num_threads(3);
  const PivField three = ProcessPair(pair.a, pair.b, PivOptions{});
  omp_set_num_threads(saved);
  ASSERT_EQ(one.size(), three.size());
  for (std::size_t k = 0; k < one.size(); ++k) {
    ASSERT_EQ(one.u[k], three.u[k]) << k;  // bit for bit
    ASSERT_EQ(one.v[k], three.v[k]) << k;
    ASSERT_EQ(one.flag[k], three.flag[k]) << k;
  }
}

// The same with the initial search used as the first pass's predictor (a 20 px shift).
TEST(ThreadsTest, InitialSearchResultIsIdenticalForAnyThreadCount) {
  synth::ParticleImageOptions image;
  image.seed = 43;
  const auto pair = synth::RenderParticlePair(image, synth::AnalyticFlow::Uniform(20.0, -11.0));
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  PivSummary summary;
  const PivField one = ProcessPair(pair.a, pair.b, PivOptions{}, {}, &summary);
  omp_set_num_threads(3);
  const PivField three = ProcessPair(pair.a, pair.b, PivOptions{});
  omp_set_num_threads(saved);
  EXPECT_TRUE(summary.search_used);
  ASSERT_EQ(one.size(), three.size());
  for (std::size_t k = 0; k < one.size(); ++k) {
    ASSERT_EQ(one.u[k], three.u[k]) << k;  // bit for bit
    ASSERT_EQ(one.v[k], three.v[k]) << k;
    ASSERT_EQ(one.flag[k], three.flag[k]) << k;
  }
}

}  // namespace
}  // namespace chutelab::piv
