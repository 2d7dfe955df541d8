#include "chutelab/ptv/detection.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <random>
#include <span>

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
  EXPECT_THROW(DetectParticles(cv::Mat(8, 8, CV_64F), o), InputError);
  // Float images are taken (issue 31, row 16), if finite.
  cv::Mat flat(8, 8, CV_32F, cv::Scalar(10));
  EXPECT_TRUE(DetectParticles(flat, o).empty());
  flat.at<float>(3, 4) = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(DetectParticles(flat, o), InputError);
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

// ---- Centres against the noise-propagated bound (issue 14) ----
//
// One particle per small image, made with synth (pixel-integrated Gaussians): bright, clipped
// (true peak 2x full scale), faint, elongated (motion blur: the image averaged along a streak)
// and touching (a second particle 3-4 px away). The measured centre error on noisy 8-bit images
// is compared with the first-order error propagated from the pixel noise through the estimator
// itself: sigma_x^2 = (noise^2 + 1/12) sum_i (dx/ds_i)^2, the derivatives taken by central
// differences on a noise-free 16-bit copy (x100 counts, so quantisation does not matter).
struct Look {
  double peak = 210;          // counts at the centre of a pixel-centred image
  double sigma = 0.75;        // px (e^-2 diameter 3 px)
  double streak_px = 0;       // motion-blur length
  double neighbour_px = 0;    // second particle at this distance (0 = none)
  double neighbour_peak = 0;  // its peak counts
};

constexpr int kPatch = 24;
constexpr double kScale = 100;  // counts per 8-bit count in the noise-free 16-bit copy

// Signal (no background) of the particle(s) at `at`, in float counts.
cv::Mat RenderSignal(const Eigen::Vector2d& at, double angle, const Look& look) {
  cv::Mat sum(kPatch, kPatch, CV_32F, cv::Scalar(0));
  synth::TracerImageOptions o;
  o.sigma_px = look.sigma;
  o.sigma_spread = 0;
  o.peak_spread = 0;
  o.background = 0;
  o.noise_std = 0;
  o.occlusion_radius_px = 0;
  o.bit_depth = 16;
  const Eigen::Vector2d along(std::cos(angle), std::sin(angle));
  const int steps = look.streak_px > 0 ? 15 : 1;
  std::vector<Eigen::Vector3d> world;
  std::vector<std::int64_t> ids;
  for (int k = 0; k < steps; ++k) {
    const double t = steps > 1 ? look.streak_px * (k / (steps - 1.0) - 0.5) : 0.0;
    const Eigen::Vector2d q = at + t * along;
    world.push_back(AtPixel(q.x(), q.y()));
    ids.push_back(0);
  }
  // Heavy (1e4 x) amplitude in 16 bits, scaled back: no clipping or rounding in the signal.
  o.peak = 6e4 / steps;
  for (std::size_t k = 0; k < world.size(); ++k) {
    cv::Mat one;
    synth::RenderTracerFrame(PlaneCamera(kPatch), std::span(&world[k], 1), std::span(&ids[k], 1), o)
        .image.convertTo(one, CV_32F, look.peak / 6e4);
    sum += one;
  }
  if (look.neighbour_px > 0) {
    const Eigen::Vector2d q = at + look.neighbour_px * Eigen::Vector2d(-along.y(), along.x());
    const Eigen::Vector3d w = AtPixel(q.x(), q.y());
    const std::int64_t id = 1;
    o.peak = 6e4;
    cv::Mat one;
    synth::RenderTracerFrame(PlaneCamera(kPatch), std::span(&w, 1), std::span(&id, 1), o)
        .image.convertTo(one, CV_32F, look.neighbour_peak / 6e4);
    sum += one;
  }
  return sum;
}

// The detection nearest to `truth` (within 1.5 px), or false.
bool Nearest(const std::vector<Particle2D>& found, const Eigen::Vector2d& truth,
             Eigen::Vector2d* out) {
  double best = 1.5;
  bool any = false;
  for (const Particle2D& p : found) {
    const double d = (Eigen::Vector2d(p.x, p.y) - truth).norm();
    if (d < best) {
      best = d;
      *out = {p.x, p.y};
      any = true;
    }
  }
  return any;
}

struct CentreFigures {
  double rms_px = 0, bound_px = 0;
  int found = 0, total = 0, clipped = 0;
  double ratio() const { return rms_px / bound_px; }
};

CentreFigures MeasureCentres(const Look& look, const DetectionOptions& base, int count,
                             std::uint64_t seed) {
  constexpr double kBackground = 10, kNoise = 2;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-0.5, 0.5), angle(0, std::numbers::pi);
  std::normal_distribution<double> noise(0, kNoise);
  DetectionOptions eight = base;
  eight.background_level = kBackground;
  DetectionOptions wide = eight;  // the noise-free 16-bit copy
  wide.background_level = kBackground * kScale;
  wide.threshold = eight.threshold * kScale;
  wide.saturation_level = 255 * kScale;
  CentreFigures fig;
  double err_sq = 0, bound_sq = 0;
  for (int n = 0; n < count; ++n) {
    const Eigen::Vector2d at(kPatch / 2 + u(rng), kPatch / 2 + u(rng));
    const cv::Mat signal = RenderSignal(at, angle(rng), look);
    cv::Mat noisy(kPatch, kPatch, CV_8U), clean(kPatch, kPatch, CV_16U);
    for (int r = 0; r < kPatch; ++r) {
      for (int c = 0; c < kPatch; ++c) {
        const double v = signal.at<float>(r, c) + kBackground;
        noisy.at<std::uint8_t>(r, c) =
            static_cast<std::uint8_t>(std::clamp(std::round(v + noise(rng)), 0.0, 255.0));
        clean.at<std::uint16_t>(r, c) =
            static_cast<std::uint16_t>(std::min(std::round(v * kScale), 255 * kScale));
      }
    }
    ++fig.total;
    Eigen::Vector2d got, ref;
    const auto found = DetectParticles(noisy, eight);
    const auto found_clean = DetectParticles(clean, wide);
    if (!Nearest(found, at, &got) || !Nearest(found_clean, at, &ref)) continue;
    ++fig.found;
    for (const Particle2D& p : found)
      fig.clipped += p.clipped && (Eigen::Vector2d(p.x, p.y) - got).norm() < 1e-6;
    err_sq += (got - at).squaredNorm();
    // Propagation: perturb each unclipped pixel of the 7x7 around the truth by +-0.5 count.
    double var = 0;
    const int cx = static_cast<int>(std::lround(at.x())),
              cy = static_cast<int>(std::lround(at.y()));
    for (int r = cy - 3; r <= cy + 3; ++r) {
      for (int c = cx - 3; c <= cx + 3; ++c) {
        const std::uint16_t v0 = clean.at<std::uint16_t>(r, c);
        if (v0 >= 255 * kScale) continue;  // clipped: the noise never reaches it
        Eigen::Vector2d plus, minus;
        cv::Mat m = clean.clone();
        m.at<std::uint16_t>(r, c) = static_cast<std::uint16_t>(v0 + kScale / 2);
        const bool ok_plus = Nearest(DetectParticles(m, wide), at, &plus);
        m.at<std::uint16_t>(r, c) = static_cast<std::uint16_t>(std::max(0.0, v0 - kScale / 2));
        const bool ok_minus = Nearest(DetectParticles(m, wide), at, &minus);
        if (ok_plus && ok_minus) var += (plus - minus).squaredNorm();  // (dx/ds)^2, 1 count
      }
    }
    bound_sq += (kNoise * kNoise + 1.0 / 12) * var;
  }
  fig.rms_px = std::sqrt(err_sq / std::max(fig.found, 1));
  fig.bound_px = std::sqrt(bound_sq / std::max(fig.found, 1));
  return fig;
}

TEST(DetectionCentres, ClippedFaintElongatedAndTouchingWithinTheNoiseBound) {
  struct Case {
    const char* name;
    Look look;
    ClippedSubpixel clipped;
    double max_ratio;  // bound on measured / propagated
    double threshold = 25;
  };
  const Case cases[] = {
      {"bright, 210 counts", {210, 0.75}, ClippedSubpixel::kFlankFit, 1.5},
      {"clipped, true peak 2x full scale, flank fit", {510, 0.75}, ClippedSubpixel::kFlankFit, 1.5},
      {"clipped, blob centroid", {510, 0.75}, ClippedSubpixel::kBlobCentroid, 1e9},
      {"clipped, 3-point fit on the flat top (before)", {510, 0.75}, ClippedSubpixel::kSame, 1e9},
      {"clipped, true peak 4x, flank fit", {1020, 0.75}, ClippedSubpixel::kFlankFit, 1.5},
      // Threshold 12 = 6 x noise, what the settings chosen from the data pick for faint images.
      {"faint, 40 counts", {40, 0.75}, ClippedSubpixel::kFlankFit, 1.5, 12},
      {"elongated, 3 px streak", {210, 0.75, 3.0}, ClippedSubpixel::kFlankFit, 1.5},
      {"touching, neighbour 3.5 px, same peak",
       {210, 0.75, 0, 3.5, 210},
       ClippedSubpixel::kFlankFit,
       1.5},
  };
  for (const Case& k : cases) {
    DetectionOptions o;
    o.clipped_subpixel = k.clipped;
    o.threshold = k.threshold;
    const CentreFigures f = MeasureCentres(k.look, o, 150, 21);
    std::printf("%-50s found %d/%d (clipped %d): rms %.4f px, propagated %.4f px, ratio %.2f\n",
                k.name, f.found, f.total, f.clipped, f.rms_px, f.bound_px, f.ratio());
    EXPECT_GE(f.found, f.total - 1) << k.name;
    EXPECT_LE(f.ratio(), k.max_ratio)
        << k.name << ": measured " << f.rms_px << " px, bound " << f.bound_px << " px";
  }
}

// Overlapping images (issue 14, item 2) in frames like a recording's: on a 12 px lattice, one
// site in three holds a pair of equal images (e^-2 diameter 3 px) at 1-4 px separation (or a
// motion-blur streak), the others one image; random orientation and sub-pixel position, noise
// 2 counts, 8-bit. Measured: pairs split into two particles, each within 1 px of its own truth,
// the centre RMS of those, and single images or streaks wrongly split.
struct SiteFrame {
  cv::Mat image;
  std::vector<Eigen::Vector2d> site;                // centre of each site's first image
  std::vector<std::vector<Eigen::Vector2d>> truth;  // images per site (pairs: two)
  std::vector<int> kind;                            // 0 single, 1 pair, 2 streak
};

SiteFrame RenderSites(double separation, double streak_px, std::uint64_t seed) {
  constexpr int kSize = 300, kStep = 12;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-0.5, 0.5), angle(0, std::numbers::pi);
  std::normal_distribution<double> noise(0, 2.0);
  SiteFrame f;
  constexpr int kSub = 15;
  std::vector<Eigen::Vector3d> points[kSub + 1];  // [0]: whole images; [1..]: streak parts
  int index = 0;
  for (int y = 10; y < kSize - 10; y += kStep) {
    for (int x = 10; x < kSize - 10; x += kStep, ++index) {
      const Eigen::Vector2d at(x + u(rng), y + u(rng));
      const double a = angle(rng);
      const Eigen::Vector2d along(std::cos(a), std::sin(a));
      const int kind = index % 3 == 1 ? (streak_px > 0 ? 2 : 1) : 0;
      f.site.push_back(at);
      f.kind.push_back(kind);
      f.truth.push_back({at});
      if (kind == 0) points[0].push_back(AtPixel(at.x(), at.y()));
      if (kind == 1) {
        const Eigen::Vector2d other = at + separation * along;
        f.truth.back().push_back(other);
        points[0].push_back(AtPixel(at.x(), at.y()));
        points[0].push_back(AtPixel(other.x(), other.y()));
      }
      if (kind == 2) {
        for (int k = 0; k < kSub; ++k) {
          const Eigen::Vector2d q = at + streak_px * (k / (kSub - 1.0) - 0.5) * along;
          points[k + 1].push_back(AtPixel(q.x(), q.y()));
        }
      }
    }
  }
  synth::TracerImageOptions o;
  o.sigma_px = 0.75;
  o.sigma_spread = 0;
  o.peak_spread = 0;
  o.background = 0;
  o.noise_std = 0;
  o.occlusion_radius_px = 0;
  o.bit_depth = 16;
  cv::Mat sum(kSize, kSize, CV_32F, cv::Scalar(0));
  for (int k = 0; k <= kSub; ++k) {
    if (points[k].empty()) continue;
    std::vector<std::int64_t> ids(points[k].size());
    for (std::size_t i = 0; i < ids.size(); ++i) ids[i] = static_cast<std::int64_t>(i);
    const double peak = k == 0 ? 210 : 210.0 / kSub;
    o.peak = 6e4;
    cv::Mat one;
    synth::RenderTracerFrame(PlaneCamera(kSize), points[k], ids, o)
        .image.convertTo(one, CV_32F, peak / 6e4);
    sum += one;
  }
  f.image.create(kSize, kSize, CV_8U);
  for (int r = 0; r < kSize; ++r) {
    for (int c = 0; c < kSize; ++c) {
      f.image.at<std::uint8_t>(r, c) = static_cast<std::uint8_t>(
          std::clamp(std::round(sum.at<float>(r, c) + 10 + noise(rng)), 0.0, 255.0));
    }
  }
  return f;
}

struct SiteFigures {
  int pairs = 0, split = 0, singles = 0, singles_split = 0, streaks = 0, streaks_split = 0;
  double split_rms_px = 0;
};

SiteFigures MeasureSites(const SiteFrame& f, const DetectionOptions& o) {
  const auto found = DetectParticles(f.image, o);
  SiteFigures fig;
  double sq = 0;
  int n = 0;
  for (std::size_t s = 0; s < f.site.size(); ++s) {
    std::vector<Eigen::Vector2d> near;
    for (const Particle2D& p : found) {
      const Eigen::Vector2d q(p.x, p.y);
      if ((q - f.site[s]).norm() < 5.0) near.push_back(q);
    }
    if (f.kind[s] == 0) {
      ++fig.singles;
      fig.singles_split += near.size() >= 2;
      continue;
    }
    if (f.kind[s] == 2) {
      ++fig.streaks;
      fig.streaks_split += near.size() >= 2;
      continue;
    }
    ++fig.pairs;
    if (near.size() != 2) continue;
    const Eigen::Vector2d& at = f.truth[s][0];
    const Eigen::Vector2d& other = f.truth[s][1];
    const bool straight = (near[0] - at).norm() + (near[1] - other).norm() <
                          (near[1] - at).norm() + (near[0] - other).norm();
    const Eigen::Vector2d p = straight ? near[0] : near[1], q = straight ? near[1] : near[0];
    if ((p - at).norm() < 1.0 && (q - other).norm() < 1.0) {
      ++fig.split;
      sq += (p - at).squaredNorm() + (q - other).squaredNorm();
      n += 2;
    }
  }
  fig.split_rms_px = n ? std::sqrt(sq / n) : 0.0;
  return fig;
}

TEST(DetectionCentres, OverlappingPairsAtOneToFourPixels) {
  DetectionOptions o;
  o.background_level = 10;
  DetectionOptions before = o;  // single-image centres, no splitting (main before issue 14 item 2)
  before.joint_fit_px = 0;
  before.split_merged = false;
  struct Row {
    double separation;
    int min_split_per_mille;  // bound on the split share
    double max_rms_px;        // bound on the centre RMS of the split pairs
  };
  // Bounds from the measured table (RESULTS.md), with margin. At 1 px the pair is barely wider
  // than one image (lambda1 - lambda2 = 0.25 px^2), so some stay whole and the centres are noisy.
  const Row rows[] = {{1.0, 700, 0.35}, {1.5, 500, 0.25}, {2.0, 900, 0.1}, {2.5, 950, 0.05},
                      {3.0, 990, 0.03}, {3.5, 990, 0.03}, {4.0, 990, 0.03}};
  for (const Row& row : rows) {
    const SiteFrame f = RenderSites(row.separation, 0, 8 + static_cast<int>(10 * row.separation));
    const SiteFigures now = MeasureSites(f, o), old = MeasureSites(f, before);
    std::printf(
        "separation %.1f px: split %d/%d (before %d), centre rms of split %.4f px (before "
        "%.4f); single images split %d/%d\n",
        row.separation, now.split, now.pairs, old.split, now.split_rms_px, old.split_rms_px,
        now.singles_split, now.singles);
    EXPECT_GE(1000 * now.split, row.min_split_per_mille * now.pairs) << row.separation;
    EXPECT_LE(now.split_rms_px, row.max_rms_px) << row.separation;
    EXPECT_LE(now.singles_split, now.singles / 100) << row.separation;
  }
  // Motion-blur streaks (one image's light spread along 2-4 px) stay whole.
  for (const double streak : {2.0, 3.0, 4.0}) {
    const SiteFigures now = MeasureSites(RenderSites(0, streak, 77), o);
    std::printf("streak %.1f px: split %d/%d; single images split %d/%d\n", streak,
                now.streaks_split, now.streaks, now.singles_split, now.singles);
    EXPECT_LE(now.streaks_split, now.streaks / 50) << streak;
    EXPECT_LE(now.singles_split, now.singles / 100) << streak;
  }
}

}  // namespace
}  // namespace chutelab::ptv
