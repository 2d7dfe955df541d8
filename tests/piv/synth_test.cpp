#include <gtest/gtest.h>

#include <cmath>

#include "chutelab/core/error.h"
#include "chutelab/synth/particle_images.h"

namespace chutelab::synth {
namespace {

TEST(ParticleImagesTest, DensityDepthAndDeterminism) {
  ParticleImageOptions options;
  options.bit_depth = 12;
  const ImagePair a = RenderParticlePair(options, AnalyticFlow::Uniform(1, 0));
  const ImagePair b = RenderParticlePair(options, AnalyticFlow::Uniform(1, 0));
  EXPECT_EQ(a.a.type(), CV_16UC1);
  double max_value = 0;
  cv::minMaxLoc(a.a, nullptr, &max_value);
  EXPECT_LE(max_value, 4095);
  EXPECT_GT(max_value, 1000);
  EXPECT_EQ(cv::countNonZero(a.a != b.a), 0);  // same seed, same images
}

TEST(ParticleImagesTest, PixelIntegratedParticleKeepsItsTotalIntensity) {
  // One particle (density so low that the image holds a single one) far from the borders:
  // the sum of pixel values is peak * 2 pi sigma^2.
  ParticleImageOptions options;
  options.width = options.height = 64;
  options.density_ppp = 1.0 / (64 * 64);
  options.bit_depth = 16;
  options.peak_intensity = 0.5;
  double total = 0;
  for (std::uint64_t seed = 1; seed < 40; ++seed) {
    options.seed = seed;
    const ImagePair pair = RenderParticlePair(options, AnalyticFlow::Uniform(0, 0));
    total = std::max(total, cv::sum(pair.a)[0] / 65535.0);
  }
  const double sigma = options.diameter_px / 4;
  EXPECT_NEAR(total, 0.5 * 2 * M_PI * sigma * sigma, 0.01);
}

TEST(ParticleImagesTest, FlowsAtKnownPoints) {
  const AnalyticFlow vortex = AnalyticFlow::LambOseen(100, 100, 4.0, 40.0);
  // The azimuthal displacement peaks at the core radius with the given value, counter-clockwise
  // in image coordinates (x right, y down).
  const Eigen::Vector2d at_core = vortex.Displacement(140, 100);
  EXPECT_NEAR(at_core.y(), 4.0, 1e-4);
  EXPECT_NEAR(at_core.x(), 0.0, 1e-12);
  EXPECT_LT(vortex.Displacement(130, 100).y(), 4.0);
  EXPECT_LT(vortex.Displacement(150, 100).y(), 4.0);
  EXPECT_NEAR(vortex.Displacement(100, 100).norm(), 0.0, 1e-12);
  const AnalyticFlow shear = AnalyticFlow::Shear(0.05, 10);
  EXPECT_NEAR(shear.Displacement(3, 30).x(), 1.0, 1e-12);
}

TEST(ParticleImagesTest, InvalidOptionsNameTheField) {
  ParticleImageOptions options;
  options.bit_depth = 10;
  try {
    RenderParticlePair(options, AnalyticFlow::Uniform(0, 0));
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("bit_depth = 10"), std::string::npos);
  }
}

TEST(GranularSurfaceTest, DenseShadedBeadsWithHighlights) {
  GranularSurfaceOptions options;
  const ImagePair pair = RenderGranularSurfacePair(options, AnalyticFlow::Uniform(2, 0));
  ASSERT_EQ(pair.a.type(), CV_8UC1);
  // Mostly covered by beads (brighter than the gaps) and with bright highlights.
  const double gap = options.gap_intensity * 255;
  const double covered = cv::countNonZero(pair.a > gap + 10) / double(pair.a.total());
  EXPECT_GT(covered, 0.6);
  double max_value = 0;
  cv::minMaxLoc(pair.a, nullptr, &max_value);
  EXPECT_GT(max_value, (options.ambient + options.diffuse) * 255);
}

}  // namespace
}  // namespace chutelab::synth
