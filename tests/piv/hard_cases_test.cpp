// Issue 3's hard cases: each gives a correct result or a clear InputError; never a crash, NaN or
// hang.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <tuple>

#include "chutelab/core/error.h"
#include "chutelab/core/image.h"
#include "chutelab/piv/piv.h"
#include "chutelab/synth/particle_images.h"
#include "piv_test_util.h"

namespace chutelab::piv {
namespace {

using testing::ErrorAgainst;

void ExpectFinite(const PivField& field) {
  for (std::size_t k = 0; k < field.size(); ++k) {
    ASSERT_TRUE(std::isfinite(field.u[k]) && std::isfinite(field.v[k])) << k;
    ASSERT_TRUE(std::isfinite(field.peak_ratio[k])) << k;
    ASSERT_LE(field.flag[k], 2) << k;
  }
}

template <class F>
std::string InputErrorOf(F&& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "no InputError";
}

TEST(HardCasesTest, UniformAndBlackImagesGiveInvalidNodesNotNaN) {
  for (int value : {0, 128, 255}) {
    const cv::Mat image(128, 128, CV_8UC1, cv::Scalar(value));
    PivSummary summary;
    const PivField field = ProcessPair(image, image, PivOptions{}, {}, &summary);
    ExpectFinite(field);
    for (std::size_t k = 0; k < field.size(); ++k) {
      EXPECT_EQ(field.flag[k], kInvalid);
      EXPECT_EQ(field.u[k], 0.0f);
    }
    EXPECT_EQ(summary.passes.back().no_texture, static_cast<int>(field.size()));
  }
}

TEST(HardCasesTest, TexturelessPatchIsReplacedFromNeighbours) {
  synth::ParticleImageOptions options;
  const auto flow = synth::AnalyticFlow::Uniform(1.2, 0.3);
  synth::ImagePair pair = synth::RenderParticlePair(options, flow);
  // A blank 40x40 patch in both images: its windows have no texture.
  pair.a(cv::Rect(100, 100, 40, 40)).setTo(0);
  pair.b(cv::Rect(100, 100, 40, 40)).setTo(0);
  const PivField field = ProcessPair(pair.a, pair.b, PivOptions{});
  ExpectFinite(field);
  const std::size_t k = field.Index(7, 7);  // centre (119.5, 119.5): inside the patch
  EXPECT_EQ(field.flag[k], kReplaced);
  EXPECT_NEAR(field.u[k], 1.2, 0.05);
  EXPECT_NEAR(field.v[k], 0.3, 0.05);
}

TEST(HardCasesTest, SaturatedImagesStayAccurate) {
  synth::ParticleImageOptions options;
  options.peak_intensity = 4.0;  // most particle cores clip at 255
  options.seed = 21;
  const auto flow = synth::AnalyticFlow::Uniform(1.4, -0.6);
  const auto pair = synth::RenderParticlePair(options, flow);
  EXPECT_GT(cv::countNonZero(pair.a == 255), 1000);
  const PivField field = ProcessPair(pair.a, pair.b, PivOptions{});
  ExpectFinite(field);
  EXPECT_LE(ErrorAgainst(field, flow, 256, 256, 16).rms, 0.05);
}

// Point-sampled Gaussian blob of e^-2 diameter 3 px.
void Blob(cv::Mat* image, double x, double y) {
  for (int r = 0; r < image->rows; ++r) {
    for (int c = 0; c < image->cols; ++c) {
      const double d2 = (c - x) * (c - x) + (r - y) * (r - y);
      image->at<std::uint16_t>(r, c) +=
          static_cast<std::uint16_t>(std::lround(40000.0 * std::exp(-d2 / (2 * 0.75 * 0.75))));
    }
  }
}

TEST(HardCasesTest, WindowWithASingleParticle) {
  cv::Mat a(32, 32, CV_16UC1, cv::Scalar(0)), b(32, 32, CV_16UC1, cv::Scalar(0));
  Blob(&a, 15.0 - 0.65, 15.5 - 0.2);
  Blob(&b, 15.0 + 0.65, 15.5 + 0.2);
  PivOptions options;
  options.passes = {{32, 0.0, 6}};
  const PivField field = ProcessPair(a, b, options);
  ASSERT_EQ(field.size(), 1u);
  EXPECT_EQ(field.flag[0], kValid);
  EXPECT_NEAR(field.u[0], 1.3, 0.05);
  EXPECT_NEAR(field.v[0], 0.4, 0.05);
}

TEST(HardCasesTest, ImageSizeNotAMultipleOfTheStep) {
  synth::ParticleImageOptions options;
  options.width = 250;
  options.height = 237;
  const auto flow = synth::AnalyticFlow::Uniform(0.7, 1.1);
  const auto pair = synth::RenderParticlePair(options, flow);
  const PivField field = ProcessPair(pair.a, pair.b, PivOptions{});
  EXPECT_EQ(field.nx, (250 - 16) / 16 + 1);
  EXPECT_EQ(field.ny, (237 - 16) / 16 + 1);
  EXPECT_DOUBLE_EQ(field.x.front(), 7.5);
  EXPECT_DOUBLE_EQ(field.x.back(), 7.5 + 16 * (field.nx - 1));
  EXPECT_LE(ErrorAgainst(field, flow, 250, 237, 16).rms, 0.02);
}

TEST(HardCasesTest, ImagesOfDifferentSizeOrDepthOrColourAreRefused) {
  const cv::Mat a(64, 64, CV_8UC1, cv::Scalar(3));
  EXPECT_NE(InputErrorOf([&] {
              ProcessPair(a, cv::Mat(64, 63, CV_8UC1), PivOptions{});
            }).find("size 63x64 differs"),
            std::string::npos);
  EXPECT_NE(InputErrorOf([&] {
              ProcessPair(a, cv::Mat(64, 64, CV_16UC1), PivOptions{});
            }).find("differs"),
            std::string::npos);
  EXPECT_NE(InputErrorOf([&] {
              ProcessPair(cv::Mat(64, 64, CV_8UC3), a, PivOptions{});
            }).find("colour image"),
            std::string::npos);
  EXPECT_NE(InputErrorOf([&] {
              ProcessPair(a, a, PivOptions{}, cv::Mat(10, 10, CV_8UC1));
            }).find("differs from the images"),
            std::string::npos);
  EXPECT_NE(InputErrorOf([&] {
              ProcessPair(cv::Mat(20, 20, CV_8UC1), cv::Mat(20, 20, CV_8UC1), PivOptions{});
            }).find("smaller than the window of piv.passes[0].window = 32"),
            std::string::npos);
}

TEST(HardCasesTest, MissingOrCorruptFileIsAnInputErrorNamingIt) {
  const auto dir = std::filesystem::temp_directory_path() / "chutelab_piv_hard";
  std::filesystem::create_directories(dir);
  const std::string corrupt = (dir / "corrupt.png").string();
  {
    std::FILE* f = std::fopen(corrupt.c_str(), "wb");
    std::fputs("\x89PNG this is not an image", f);
    std::fclose(f);
  }
  EXPECT_NE(InputErrorOf([&] { ReadImage(corrupt); }).find("corrupt.png"), std::string::npos);
  EXPECT_NE(InputErrorOf([&] { ReadImage((dir / "missing.png").string()); }).find("not found"),
            std::string::npos);
  std::filesystem::remove_all(dir);
}

TEST(HardCasesTest, AllMaskedImageIsInvalidEverywhere) {
  synth::ParticleImageOptions options;
  const auto pair = synth::RenderParticlePair(options, synth::AnalyticFlow::Uniform(1, 1));
  const cv::Mat mask(256, 256, CV_8UC1, cv::Scalar(0));
  const PivField field = ProcessPair(pair.a, pair.b, PivOptions{}, mask);
  ExpectFinite(field);
  for (std::size_t k = 0; k < field.size(); ++k) EXPECT_EQ(field.flag[k], kInvalid);
}

TEST(HardCasesTest, MaskedHalfIsInvalidAndNeverFilledTheRestIsAccurate) {
  synth::ParticleImageOptions options;
  const auto flow = synth::AnalyticFlow::Uniform(1.5, 0.5);
  auto pair = synth::RenderParticlePair(options, flow);
  cv::Mat mask(256, 256, CV_8UC1, cv::Scalar(255));
  mask(cv::Rect(0, 0, 120, 256)).setTo(0);
  // Garbage in the masked part must not matter.
  cv::randu(pair.b(cv::Rect(0, 0, 120, 256)), 0, 255);
  const PivField field = ProcessPair(pair.a, pair.b, PivOptions{}, mask);
  ExpectFinite(field);
  for (int j = 0; j < field.ny; ++j) {
    for (int i = 0; i < field.nx; ++i) {
      const std::size_t k = field.Index(i, j);
      if (field.x[i] + 8 <= 120) {
        EXPECT_EQ(field.flag[k], kInvalid) << i << "," << j;  // fully masked windows
      } else if (field.x[i] - 8 >= 120 && field.y[j] > 16 && field.y[j] < 239 && field.x[i] < 239) {
        EXPECT_NEAR(field.u[k], 1.5, 0.05);
        EXPECT_NEAR(field.v[k], 0.5, 0.05);
      }
    }
  }
}

TEST(HardCasesTest, FlowReversingSignAcrossTheField) {
  synth::ParticleImageOptions options;
  options.seed = 31;
  // u = 3 sin(2 pi y / 256), v = 3 sin(2 pi x / 256): both change sign inside the image.
  const auto flow = synth::AnalyticFlow::Sinusoid(3.0, 256.0);
  const auto pair = synth::RenderParticlePair(options, flow);
  const PivField field = ProcessPair(pair.a, pair.b, PivOptions{});
  EXPECT_LE(ErrorAgainst(field, flow, 256, 256, 16).rms, 0.05);
}

TEST(HardCasesTest, DisplacementLargerThanHalfTheWindowWithALargerFirstWindow) {
  synth::ParticleImageOptions options;
  options.seed = 41;
  const auto flow = synth::AnalyticFlow::Uniform(20.0, -11.0);  // > 16 px: half of 32
  const auto pair = synth::RenderParticlePair(options, flow);
  PivOptions options_piv;
  options_piv.passes = {{64, 0.5, 2}, {32, 0.5, 2}, {16, 0.0, 6}};
  const PivField field = ProcessPair(pair.a, pair.b, options_piv);
  const auto e = ErrorAgainst(field, flow, 256, 256, 32);
  EXPECT_LE(e.rms, 0.02);
  EXPECT_EQ(e.outlier_fraction, 0.0);
}

// Displacements beyond a quarter of the default 32 px first window. The first pass alone handles
// about a third of it (12 px was recovered before the initial search existed); the automatic
// initial search (a pass on half-resolution images) is used beyond 32/3 px.
TEST(HardCasesTest, LargeUniformShiftsWithTheDefaultScheme) {
  for (const auto& [u, v, seed] : {std::tuple{12.0, 0.0, 42}, std::tuple{14.0, 4.0, 46},
                                   std::tuple{20.0, -11.0, 43}, std::tuple{-20.0, 0.0, 44}}) {
    synth::ParticleImageOptions options;
    options.seed = seed;
    const auto flow = synth::AnalyticFlow::Uniform(u, v);
    const auto pair = synth::RenderParticlePair(options, flow);
    PivSummary summary;
    const PivField field = ProcessPair(pair.a, pair.b, PivOptions{}, {}, &summary);
    const auto e = ErrorAgainst(field, flow, 256, 256, 32);
    EXPECT_EQ(summary.search_used, std::hypot(u, v) > 32.0 / 3) << "shift " << u << ", " << v;
    EXPECT_LE(e.rms, 0.02) << "shift " << u << ", " << v;
    EXPECT_EQ(e.outlier_fraction, 0.0) << "shift " << u << ", " << v;
  }
}

// Beyond what one search level holds (a third of twice the 32 px window): the search runs its
// own search on images halved again (issue 34, item 2).
TEST(HardCasesTest, ShiftBeyondOneSearchLevelUsesTwo) {
  synth::ParticleImageOptions options;
  options.width = 512;
  options.seed = 47;
  const auto flow = synth::AnalyticFlow::Uniform(35.0, -6.0);
  const auto pair = synth::RenderParticlePair(options, flow);
  PivSummary summary;
  const PivField field = ProcessPair(pair.a, pair.b, PivOptions{}, {}, &summary);
  const auto e = ErrorAgainst(field, flow, 512, 256, 32);
  EXPECT_EQ(summary.search_levels, 2);
  EXPECT_LE(e.rms, 0.02);
  EXPECT_EQ(e.beyond_1px, 0);
}

// Issue 34's large displacements with the defaults: a Lamb-Oseen vortex (peak 12 px at 80 px) in
// a 15 px stream, 27 px at its peak, on 800 x 400 px; clean, and with 20 % noise and 20 % of the
// particles lost out of the sheet (three pairs: the bound is a share of about 3300 vectors). The
// sheet is a top hat, so loss is particles leaving; in a Gaussian sheet every particle's
// brightness also changes between the images (bench/RESULTS.md: 0.33 px there).
TEST(HardCasesTest, VortexInAStreamWithA27PixelPeak) {
  auto flow = synth::AnalyticFlow::LambOseen(400.0, 200.0, 12.0, 80.0);
  flow.u_px = 15.0;
  for (const bool noisy : {false, true}) {
    double sum2 = 0.0;
    int nodes = 0, beyond = 0;
    for (int k = 0; k < (noisy ? 3 : 1); ++k) {
      synth::ParticleImageOptions options;
      options.width = 800;
      options.height = 400;
      options.noise_std = noisy ? 0.2 : 0.01;
      options.out_of_plane_loss = noisy ? 0.2 : 0.0;
      options.seed = 60 + k + (noisy ? 10 : 0);
      const auto pair = synth::RenderParticlePair(options, flow);
      const auto e = ErrorAgainst(ProcessPair(pair.a, pair.b, PivOptions{}), flow, 800, 400, 16);
      sum2 += e.rms * e.rms * e.nodes;
      nodes += e.nodes;
      beyond += e.beyond_1px;
    }
    const double rms = std::sqrt(sum2 / nodes);
    const double share = static_cast<double>(beyond) / nodes;
    RecordProperty(noisy ? "noisy_rms_px" : "clean_rms_px", std::to_string(rms));
    EXPECT_LE(rms, noisy ? 0.3 : 0.2) << (noisy ? "20 % noise and loss" : "clean");
    EXPECT_LE(share, noisy ? 0.005 : 0.002) << (noisy ? "20 % noise and loss" : "clean");
  }
}

// A flow reversing sign with displacements beyond a quarter of the first window: linear shear
// u = 0.1 (y - 127.5), from -12.8 px at the top to +12.8 px at the bottom, with the default
// options (initial search on): the search's field, if used, must not confuse the two signs.
TEST(HardCasesTest, LargeFlowReversingSignWithTheDefaultScheme) {
  synth::ParticleImageOptions options;
  options.seed = 45;
  const auto flow = synth::AnalyticFlow::Shear(0.1, 127.5);
  const auto pair = synth::RenderParticlePair(options, flow);
  const PivField field = ProcessPair(pair.a, pair.b, PivOptions{});
  const auto e = ErrorAgainst(field, flow, 256, 256, 32);
  RecordProperty("rms_px", std::to_string(e.rms));
  EXPECT_LE(e.rms, 0.1);
  EXPECT_EQ(e.outlier_fraction, 0.0);
}

}  // namespace
}  // namespace chutelab::piv
