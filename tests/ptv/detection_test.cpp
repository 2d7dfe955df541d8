#include "chutelab/ptv/detection.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "chutelab/core/error.h"
#include "chutelab/synth/tracers.h"

namespace chutelab::ptv {
namespace {

// A camera looking along +Z at the plane Z = 1 m: pixel = 1000 (X, Y) + (cx, cy), so tests place
// particles at chosen pixels.
synth::PinholeCamera PlaneCamera(int size) {
  synth::PinholeCamera cam;
  cam.image_size = cv::Size(size, size);
  cam.fx = cam.fy = 1000;
  cam.cx = cam.cy = 0;
  return cam;
}

Eigen::Vector3d AtPixel(double x, double y) { return {x / 1000.0, y / 1000.0, 1.0}; }

struct Spots {
  synth::RenderedFrame frame;
  std::vector<Eigen::Vector2d> truth;
};

Spots RenderSpots(const std::vector<Eigen::Vector2d>& pixels, int size, double sigma,
                  double noise = 2.0) {
  std::vector<Eigen::Vector3d> world;
  std::vector<std::int64_t> ids;
  for (std::size_t i = 0; i < pixels.size(); ++i) {
    world.push_back(AtPixel(pixels[i].x(), pixels[i].y()));
    ids.push_back(static_cast<std::int64_t>(i));
  }
  synth::TracerImageOptions o;
  o.sigma_px = sigma;
  o.sigma_spread = 0;
  o.noise_std = noise;
  o.occlusion_radius_px = 0;
  return {synth::RenderTracerFrame(PlaneCamera(size), world, ids, o, 3), pixels};
}

// Isolated particles on a 12 px lattice with random sub-pixel offsets.
std::vector<Eigen::Vector2d> Lattice(int size, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  std::vector<Eigen::Vector2d> p;
  for (int y = 8; y < size - 8; y += 12) {
    for (int x = 8; x < size - 8; x += 12) p.emplace_back(x + u(rng), y + u(rng));
  }
  return p;
}

double RmsError(const std::vector<Particle2D>& found, const std::vector<Eigen::Vector2d>& truth,
                int* matched) {
  double sq = 0;
  *matched = 0;
  for (const Particle2D& p : found) {
    double best = 1e9;
    for (const auto& t : truth) best = std::min(best, (t - Eigen::Vector2d(p.x, p.y)).norm());
    if (best < 1.0) {
      sq += best * best;
      ++*matched;
    }
  }
  return *matched ? std::sqrt(sq / *matched) : 1e9;
}

// The measured choice of estimator: the three-point Gaussian fit beats the centroids for
// 2-3 px particle images (figures in bench/RESULTS.md).
TEST(Detection, GaussianSubpixelIsMostAccurateAndFindsEveryIsolatedParticle) {
  for (double sigma : {0.55, 0.8}) {
    const auto pixels = Lattice(240, 5);
    const Spots spots = RenderSpots(pixels, 240, sigma);
    double err[3];
    const Subpixel kinds[3] = {Subpixel::kGaussian3, Subpixel::kCentroid3, Subpixel::kCentroid5};
    for (int k = 0; k < 3; ++k) {
      DetectionOptions o;
      o.background_level = 10;
      o.subpixel = kinds[k];
      const auto found = DetectParticles(spots.frame.image, o);
      int matched = 0;
      err[k] = RmsError(found, pixels, &matched);
      EXPECT_EQ(found.size(), pixels.size()) << "sigma " << sigma;
      EXPECT_EQ(matched, static_cast<int>(pixels.size()));
    }
    std::printf("sigma %.2f px: rms error gaussian %.4f, centroid3 %.4f, centroid5 %.4f px\n",
                sigma, err[0], err[1], err[2]);
    EXPECT_LE(err[0], 0.05) << "sigma " << sigma;
    EXPECT_LT(err[0], err[1]);
    EXPECT_LT(err[0], err[2]);
  }
}

TEST(Detection, TouchingParticleImagesAreSplit) {
  // Pairs 2.2 px apart: their images touch (e^-2 diameter 2.8 px) but keep two maxima.
  std::vector<Eigen::Vector2d> pixels;
  for (int i = 0; i < 6; ++i) {
    pixels.emplace_back(20 + 18 * i, 30.3);
    pixels.emplace_back(22.2 + 18 * i, 30.3 + 0.4 * (i % 2));
  }
  const Spots spots = RenderSpots(pixels, 128, 0.7);
  DetectionOptions o;
  o.background_level = 10;
  const auto found = DetectParticles(spots.frame.image, o);
  EXPECT_EQ(found.size(), pixels.size());
  int matched = 0;
  EXPECT_LE(RmsError(found, pixels, &matched), 0.35);
  EXPECT_EQ(matched, static_cast<int>(pixels.size()));
}

TEST(Detection, DarkParticlesSixteenBitAndSizeIntensity) {
  const auto pixels = Lattice(96, 9);
  const Spots spots = RenderSpots(pixels, 96, 0.8);
  cv::Mat inverted = 255 - spots.frame.image;
  cv::Mat wide;
  inverted.convertTo(wide, CV_16U, 256.0);
  DetectionOptions o;
  o.polarity = Polarity::kDark;
  o.background_level = (255 - 10) * 256.0;
  o.threshold = 25 * 256.0;
  const auto found = DetectParticles(wide, o);
  ASSERT_EQ(found.size(), pixels.size());
  int matched = 0;
  EXPECT_LE(RmsError(found, pixels, &matched), 0.05);
  for (const Particle2D& p : found) {
    EXPECT_GE(p.area_px, 2);
    EXPECT_GT(p.intensity, p.peak);
    EXPECT_GT(p.peak, 0.5 * 160 * 256);
  }
}

TEST(Detection, BackgroundRemovalAndRoiMask) {
  const int size = 96;
  const auto pixels = Lattice(size, 4);
  // A static background with a gradient and bright fixed blobs (reflections), under moving
  // particles: the per-pixel median over frames removes it.
  cv::Mat fixed(size, size, CV_8U);
  for (int y = 0; y < size; ++y) {
    for (int x = 0; x < size; ++x) fixed.at<std::uint8_t>(y, x) = static_cast<std::uint8_t>(x / 2);
  }
  fixed(cv::Rect(48, 48, 5, 5)).setTo(120);
  std::vector<cv::Mat> frames;
  std::vector<Eigen::Vector2d> last;
  for (int f = 0; f < 9; ++f) {
    std::vector<Eigen::Vector2d> moved;
    for (const auto& p : pixels) moved.emplace_back(p.x() + 1.3 * f - 5, p.y() + 0.7 * f - 3);
    Spots s = RenderSpots(moved, size, 0.7);
    cv::Mat image;
    cv::add(s.frame.image, fixed, image);
    frames.push_back(image);
    last = moved;
  }
  DetectionOptions o;
  const auto naive = DetectParticles(frames.back(), o);
  const cv::Mat bg = EstimateBackground(frames, BackgroundMethod::kMedian);
  const auto found = DetectParticles(frames.back(), o, bg);
  int matched = 0;
  std::vector<Eigen::Vector2d> inside;
  for (const auto& p : last) {
    if (p.x() > 1.5 && p.y() > 1.5 && p.x() < size - 2.5 && p.y() < size - 2.5) inside.push_back(p);
  }
  EXPECT_LE(RmsError(found, inside, &matched), 0.12);
  EXPECT_GE(matched, static_cast<int>(inside.size()) - 2);
  EXPECT_LE(found.size(), inside.size() + 1);
  // Without background removal the fixed bright blob is taken for a particle; with it, not.
  auto near_blob = [](const std::vector<Particle2D>& list) {
    int n = 0;
    for (const Particle2D& p : list) n += std::hypot(p.x - 50.0, p.y - 50.0) < 1.5;
    return n;
  };
  EXPECT_GE(near_blob(naive), 1);
  EXPECT_EQ(near_blob(found), 0);
  // Minimum background too.
  const cv::Mat bg_min = EstimateBackground(frames, BackgroundMethod::kMinimum);
  EXPECT_GE(static_cast<int>(DetectParticles(frames.back(), o, bg_min).size()),
            static_cast<int>(inside.size()) - 3);
  // ROI: only the left half.
  cv::Mat mask(size, size, CV_8U, cv::Scalar(0));
  mask.colRange(0, size / 2).setTo(255);
  const auto left = DetectParticles(frames.back(), o, bg, mask);
  EXPECT_FALSE(left.empty());
  for (const Particle2D& p : left) EXPECT_LT(p.x, size / 2.0);
  EXPECT_LT(left.size(), found.size());
}

// The 8-bit fast path (16-pixel block skip) must find exactly what the plain scalar path finds
// on the same values stored in 16 bits, for both polarities, with and without a background
// image, and for a fractional constant background.
TEST(Detection, EightBitFastPathMatchesScalarPath) {
  const auto pixels = Lattice(200, 13);
  const Spots spots = RenderSpots(pixels, 200, 0.6, 4.0);
  cv::Mat bg(200, 200, CV_8U);
  for (int y = 0; y < 200; ++y) {
    for (int x = 0; x < 200; ++x) bg.at<std::uint8_t>(y, x) = static_cast<std::uint8_t>(5 + x % 9);
  }
  for (const bool dark : {false, true}) {
    for (const bool with_bg : {false, true}) {
      cv::Mat image = dark ? cv::Mat(255 - spots.frame.image) : spots.frame.image;
      cv::Mat background = with_bg ? (dark ? cv::Mat(255 - bg) : bg) : cv::Mat();
      DetectionOptions o;
      o.polarity = dark ? Polarity::kDark : Polarity::kBright;
      o.background_level = dark ? 244.6 : 10.4;
      o.threshold = 20.5;
      cv::Mat image16, background16;
      image.convertTo(image16, CV_16U);
      if (with_bg) background.convertTo(background16, CV_16U);
      const auto fast = DetectParticles(image, o, background);
      const auto plain = DetectParticles(image16, o, background16);
      ASSERT_EQ(fast.size(), plain.size()) << dark << with_bg;
      EXPECT_GE(fast.size(), pixels.size() - 2);
      for (std::size_t i = 0; i < fast.size(); ++i) {
        EXPECT_EQ(fast[i].x, plain[i].x);
        EXPECT_EQ(fast[i].y, plain[i].y);
      }
    }
  }
}

TEST(Detection, BorderEmptyFramesAndBadInput) {
  const Spots spots = RenderSpots({{0.2, 40.0}, {40.0, 40.0}, {95.0, 20.0}}, 96, 0.7);
  DetectionOptions o;
  o.background_level = 10;
  EXPECT_EQ(DetectParticles(spots.frame.image, o).size(), 1u);  // border peaks dropped
  o.reject_border_peaks = false;
  const auto all = DetectParticles(spots.frame.image, o);
  EXPECT_EQ(all.size(), 3u);
  for (const Particle2D& p : all) EXPECT_TRUE(std::isfinite(p.x) && std::isfinite(p.y));

  const cv::Mat empty(64, 64, CV_8U, cv::Scalar(10));
  EXPECT_TRUE(DetectParticles(empty, o).empty());
  EXPECT_THROW(DetectParticles(cv::Mat(), o), InputError);
  EXPECT_THROW(DetectParticles(cv::Mat(8, 8, CV_8UC3), o), InputError);
  EXPECT_THROW(DetectParticles(cv::Mat(8, 8, CV_32F), o), InputError);
  EXPECT_THROW(DetectParticles(empty, o, cv::Mat(), cv::Mat(10, 10, CV_8U)), InputError);
  EXPECT_THROW(DetectParticles(empty, o, cv::Mat(64, 64, CV_16U)), InputError);
  DetectionOptions bad;
  bad.threshold = -1;
  std::string why;
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_NE(why.find("threshold"), std::string::npos);
  try {
    DetectParticles(empty, bad);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("ptv.detection.threshold"), std::string::npos);
  }
}

}  // namespace
}  // namespace chutelab::ptv
