#include "chutelab/ptv/correspondence.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <numbers>
#include <random>

#include "chutelab/core/error.h"
#include "ptv_test_util.h"

namespace chutelab::ptv {
namespace {

using testing::MakeRig;
using testing::Rig;

struct Scene {
  synth::FrameTruth truth;
  std::array<synth::RenderedFrame, 3> frames;
  std::array<std::vector<Particle2D>, 3> detected;
  DetectionOptions detection;
  std::array<ForegroundView, 3> views;
};

// 2.2 px particle images (e^-2 diameter), 8-bit with background 10 and noise 2 counts.
synth::TracerImageOptions TestImages() {
  synth::TracerImageOptions o;
  o.sigma_px = 0.55;
  return o;
}

const Eigen::Vector3d kLo(-0.018, -0.018, -0.008), kHi(0.018, 0.018, 0.008);

Scene MakeScene(const Rig& rig, int tracers, std::uint64_t seed, bool chute = false,
                const synth::TracerImageOptions& images = TestImages()) {
  Scene scene;
  scene.detection.background_level = 10;
  synth::TracerSetOptions set;
  set.box_min = kLo;
  set.box_max = kHi;
  set.tracers = tracers;
  set.frames = 1;
  set.seed = seed;
  std::vector<synth::TruthTrack> tracks;
  if (chute) {
    synth::ChuteStreamOptions flow;
    flow.radius_m = 0.05;
    tracks = synth::GenerateChuteTracers(flow, set);
  } else {
    synth::VortexOptions flow;
    tracks = synth::GenerateVortexTracers(flow, set);
  }
  scene.truth = synth::TruthAtFrame(tracks, 0);
  for (int c = 0; c < 3; ++c) {
    scene.frames[c] = synth::RenderTracerFrame(rig.truth[c], scene.truth.positions, scene.truth.ids,
                                               images, seed);
    scene.detected[c] = DetectParticles(scene.frames[c].image, scene.detection);
    scene.views[c] = {&scene.frames[c].image, nullptr, &scene.detection};
  }
  return scene;
}

struct Score {
  double yield_all = 0;      // reconstructed / truth particles in the box
  double yield_visible = 0;  // reconstructed / truth particles visible in all three cameras
  double ghosts = 0;         // unmatched reconstructions / reconstructions
  double rms_error_m = 0;
  double ppp = 0;
  std::vector<int> truth_of;  // per match: truth index or -1
};

Score Evaluate(const Scene& scene, const std::vector<Match3D>& matches, double match_radius_m,
               cv::Size size) {
  Score s;
  const std::size_t n = scene.truth.positions.size();
  std::vector<char> taken(n, 0);
  int good = 0, visible = 0, good_visible = 0;
  double sq = 0;
  std::vector<char> all3(n, 0);
  for (std::size_t i = 0; i < n; ++i) {
    all3[i] =
        scene.frames[0].visible[i] && scene.frames[1].visible[i] && scene.frames[2].visible[i];
    visible += all3[i];
  }
  for (const Match3D& m : matches) {
    int best = -1;
    double best_d = match_radius_m;
    for (std::size_t i = 0; i < n; ++i) {
      const double d = (scene.truth.positions[i] - m.world).norm();
      if (!taken[i] && d < best_d) {
        best_d = d;
        best = static_cast<int>(i);
      }
    }
    s.truth_of.push_back(best);
    if (best >= 0) {
      taken[best] = 1;
      ++good;
      good_visible += all3[best];
      sq += best_d * best_d;
    }
  }
  s.yield_all = n ? static_cast<double>(good) / n : 1;
  s.yield_visible = visible ? static_cast<double>(good_visible) / visible : 1;
  s.ghosts = matches.empty() ? 0 : 1.0 - static_cast<double>(good) / matches.size();
  s.rms_error_m = good ? std::sqrt(sq / good) : 0;
  double drawn = 0;
  for (int c = 0; c < 3; ++c) {
    for (auto v : scene.frames[c].visible) drawn += v;
  }
  s.ppp = drawn / 3.0 / size.area();
  return s;
}

// What a single-frame method can reach: the fraction of true particles whose image is drawn in
// at least 2 / in all 3 cameras, and whose image is separable there, i.e. detected (a detection
// within 0.5 px) with no other drawn image within `separation_px` (so not merged with one).
struct Ceiling {
  double drawn2 = 0, drawn3 = 0;
  double separable2 = 0, separable3 = 0;
};

Ceiling MeasureCeiling(const Scene& scene, double separation_px) {
  const std::size_t n = scene.truth.positions.size();
  std::array<std::vector<char>, 3> drawn, separable;
  for (int c = 0; c < 3; ++c) {
    const synth::RenderedFrame& f = scene.frames[c];
    drawn[c].assign(n, 0);
    separable[c].assign(n, 0);
    std::vector<Eigen::Vector2d> found;
    for (const Particle2D& p : scene.detected[c]) found.emplace_back(p.x, p.y);
    for (std::size_t i = 0; i < n; ++i) {
      if (!f.visible[i]) continue;
      drawn[c][i] = 1;
      bool alone = true;
      for (std::size_t j = 0; j < n && alone; ++j) {
        alone = j == i || !f.visible[j] || (f.pixel[j] - f.pixel[i]).norm() >= separation_px;
      }
      bool detected = false;
      for (const auto& q : found) detected = detected || (q - f.pixel[i]).norm() < 0.5;
      separable[c][i] = alone && detected;
    }
  }
  Ceiling out;
  for (std::size_t i = 0; i < n; ++i) {
    const int d = drawn[0][i] + drawn[1][i] + drawn[2][i];
    const int s = separable[0][i] + separable[1][i] + separable[2][i];
    out.drawn2 += d >= 2;
    out.drawn3 += d == 3;
    out.separable2 += s >= 2;
    out.separable3 += s == 3;
  }
  for (double* v : {&out.drawn2, &out.drawn3, &out.separable2, &out.separable3}) *v /= n;
  return out;
}

class CorrespondenceDensity
    : public ::testing::TestWithParam<std::tuple<double, double, double, bool, int>> {};

// The bounds: 0.005 ppp >= 99 % reconstructed, <= 0.5 % ghosts; 0.02 ppp >= 95 %,
// <= 2 % ghosts; position error within 1.5x the centroid noise propagated through the rig.
TEST_P(CorrespondenceDensity, YieldGhostsAndPositionError) {
  const auto [ppp_target, min_yield, max_ghosts, share, ipr] = GetParam();
  const cv::Size size(256, 256);
  const Rig rig = MakeRig(kLo, kHi, size);
  const int tracers = static_cast<int>(ppp_target * size.area() * 1.12);
  double yield = 0, ghosts = 0, ppp = 0, ratio = 0, separable2 = 0, drawn2 = 0;
  int runs = 0;
  for (std::uint64_t seed : {11u, 12u}) {
    const Scene scene = MakeScene(rig, tracers, seed);
    CorrespondenceOptions options;
    options.keep_pairs = true;
    options.share_merged_images = share;
    options.ipr_passes = ipr;
    const Matcher matcher(rig.pointers(), options);
    CorrespondenceStats stats;
    const std::vector<Match3D> matches = matcher.Match(scene.detected, &stats, scene.views);
    const Score score = Evaluate(scene, matches, 3e-4, size);
    const Ceiling ceiling = MeasureCeiling(scene, 2.0);
    std::printf(
        "ceiling: drawn in >=2 cameras %.4f, in 3 %.4f; separable (detected, no other image "
        "within 2 px) in >=2 %.4f, in 3 %.4f\n",
        ceiling.drawn2, ceiling.drawn3, ceiling.separable2, ceiling.separable3);
    separable2 += ceiling.separable2;
    drawn2 += ceiling.drawn2;
    // Expected error: centroid noise times sqrt(trace(covariance for 1 px)).
    // Centroid noise: RMS error of the 2-D centres the correct triplets used.
    double noise_sq = 0;
    int noise_n = 0;
    for (std::size_t m = 0; m < matches.size(); ++m) {
      if (score.truth_of[m] < 0 || matches[m].camera_count != 3 || matches[m].pass > 0) continue;
      for (int c = 0; c < 3; ++c) {
        const Particle2D& p = scene.detected[c][matches[m].particle[c]];
        noise_sq +=
            (Eigen::Vector2d(p.x, p.y) - scene.frames[c].pixel[score.truth_of[m]]).squaredNorm() /
            2;
        ++noise_n;
      }
    }
    const double noise = std::sqrt(noise_sq / std::max(noise_n, 1));
    double expected_sq = 0, error_sq = 0;
    int n = 0;
    for (std::size_t m = 0; m < matches.size(); ++m) {
      if (score.truth_of[m] < 0 || matches[m].camera_count != 3 || matches[m].pass > 0) continue;
      std::array<Eigen::Vector2d, 3> px;
      for (int c = 0; c < 3; ++c) {
        const Particle2D& p = scene.detected[c][matches[m].particle[c]];
        px[c] = Eigen::Vector2d(p.x, p.y);
      }
      error_sq += (matches[m].world - scene.truth.positions[score.truth_of[m]]).squaredNorm();
      const auto cams = rig.pointers();
      const auto tp = calibration::Triangulate(cams, px);
      expected_sq += noise * noise * tp.covariance.trace();
      ++n;
    }
    const double expected = std::sqrt(expected_sq / std::max(n, 1));
    const double triplet_rms = std::sqrt(error_sq / std::max(n, 1));
    std::printf(
        "ppp %.4f: truth %zu, matches %zu (pairs %lld), yield %.4f (visible-in-3 %.4f), "
        "ghosts %.4f, rms %.2f um, expected %.2f um (noise %.3f px)\n",
        score.ppp, scene.truth.positions.size(), matches.size(),
        static_cast<long long>(stats.pairs), score.yield_all, score.yield_visible, score.ghosts,
        score.rms_error_m * 1e6, expected * 1e6, noise);
    yield += score.yield_all;
    ghosts += score.ghosts;
    ppp += score.ppp;
    ratio = std::max(ratio, triplet_rms / expected);
    ++runs;
  }
  yield /= runs;
  ghosts /= runs;
  ppp /= runs;
  separable2 /= runs;
  drawn2 /= runs;
  EXPECT_NEAR(ppp, ppp_target, 0.25 * ppp_target);
  EXPECT_LE(ratio, 1.5);
  const std::string figures = fmt::format(
      "measured yield {:.4f} (bound {}), ghosts {:.4f} (bound {}), error ratio {:.3f}; "
      "single-frame ceiling: drawn in >= 2 cameras {:.4f}, separable (no other image within "
      "2 px) in >= 2 cameras {:.4f}",
      yield, min_yield, ghosts, max_ghosts, ratio, drawn2, separable2);
  EXPECT_LE(ghosts, max_ghosts) << figures;
  EXPECT_GE(yield, min_yield) << figures;
}

INSTANTIATE_TEST_SUITE_P(Bounds, CorrespondenceDensity,
                         // 0.005 ppp with merged images shared (strict once-rule: 98.9 %).
                         // Iterative reconstruction with its default ghost control: 0.02 ppp
                         // 0.9538 / 0.0131 here (8 seed pairs 11-26: yield 0.951-0.962, ghosts
                         // 0.012-0.0195; without the ghost control 0.019-0.028); it is what the
                         // settings chosen from the data use at this density. One pass at
                         // 0.02 ppp is guarded at its measured level (yield 0.843): about 30 %
                         // of the particles overlap a neighbour within 2 px in two of the three
                         // cameras (separable in >= 2 cameras: 0.70), and a particle merged in
                         // two cameras has one clean image.
                         // (ppp, min yield, max ghosts, share merged images, IPR passes)
                         ::testing::Values(std::make_tuple(0.005, 0.99, 0.005, true, 0),
                                           std::make_tuple(0.005, 0.99, 0.005, false, 4),
                                           std::make_tuple(0.02, 0.82, 0.02, false, 0),
                                           std::make_tuple(0.02, 0.95, 0.02, false, 4)));

// Renders `positions` in each camera of the rig and detects them.
struct Views {
  std::array<synth::RenderedFrame, 3> frames;
  std::array<std::vector<Particle2D>, 3> detected;
  std::array<ForegroundView, 3> views;
  DetectionOptions detection;
};
std::unique_ptr<Views> RenderAndDetect(const std::vector<synth::PinholeCamera>& cams,
                                       const std::vector<Eigen::Vector3d>& positions) {
  auto v = std::make_unique<Views>();
  v->detection.background_level = 10;
  std::vector<std::int64_t> ids(positions.size());
  for (std::size_t i = 0; i < ids.size(); ++i) ids[i] = static_cast<std::int64_t>(i);
  for (int c = 0; c < 3; ++c) {
    v->frames[c] = synth::RenderTracerFrame(cams[c], positions, ids, TestImages(), 1);
    v->detected[c] = DetectParticles(v->frames[c].image, v->detection);
    v->views[c] = {&v->frames[c].image, nullptr, &v->detection};
  }
  return v;
}

int CountNear(const std::vector<Match3D>& matches, const Eigen::Vector3d& p, double r = 2e-4) {
  int n = 0;
  for (const Match3D& m : matches) n += (m.world - p).norm() < r;
  return n;
}

TEST(Correspondence, IterativeGhostControlOptionsAreChecked) {
  std::string why;
  CorrespondenceOptions o;
  EXPECT_TRUE(o.IsValid(&why)) << why;
  o.ipr_first_residual_scale = 0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("ipr_first_residual_scale"), std::string::npos) << why;
  o = {};
  o.ipr_pairs_from_pass = 0;
  EXPECT_FALSE(o.IsValid(&why));
  o = {};
  o.ipr_prune_overlap_px = -1;
  EXPECT_FALSE(o.IsValid(&why));
  o = {};
  o.ipr_min_pair_intensity = 1;
  EXPECT_FALSE(o.IsValid(&why));
  o = {};
  o.ipr_fragment_reach_px = -1;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("ipr_fragment_reach_px"), std::string::npos) << why;
  o = {};
  o.ipr_fragment_intensity = 1.5;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("ipr_fragment_intensity"), std::string::npos) << why;
}

// Hard case: the reconstruction on frames saturated over half their width (a lamp's reflection)
// and on frames saturated everywhere: finite particles, the unsaturated half's found, and at
// most a few from a white frame.
TEST(Correspondence, IterativeReconstructionOnSaturatedFrames) {
  const cv::Size size(256, 256);
  const Rig rig = MakeRig(kLo, kHi, size);
  Scene scene = MakeScene(rig, static_cast<int>(0.01 * size.area()), 21);
  CorrespondenceOptions options;
  options.keep_pairs = true;
  options.ipr_passes = 4;
  const Matcher matcher(rig.pointers(), options);
  const std::vector<Match3D> clean = matcher.Match(scene.detected, nullptr, scene.views);
  for (int c = 0; c < 3; ++c) {
    scene.frames[c].image.colRange(size.width / 2, size.width).setTo(255);
    scene.detected[c] = DetectParticles(scene.frames[c].image, scene.detection);
  }
  const std::vector<Match3D> half = matcher.Match(scene.detected, nullptr, scene.views);
  EXPECT_GT(half.size(), clean.size() / 4) << half.size() << " of " << clean.size();
  EXPECT_LT(half.size(), clean.size());
  for (const Match3D& m : half) EXPECT_TRUE(m.world.allFinite());
  for (int c = 0; c < 3; ++c) {
    scene.frames[c].image.setTo(255);
    scene.detected[c] = DetectParticles(scene.frames[c].image, scene.detection);
  }
  const std::vector<Match3D> white = matcher.Match(scene.detected, nullptr, scene.views);
  std::printf("particles: clean %zu, half saturated %zu, white %zu\n", clean.size(), half.size(),
              white.size());
  for (const Match3D& m : white) EXPECT_TRUE(m.world.allFinite());
  EXPECT_LE(white.size(), 4u) << white.size();
}

TEST(Correspondence, OccludedAndMaskedParticlesNeedPairs) {
  const cv::Size size(256, 256);
  const Rig rig = MakeRig(kLo, kHi, size);
  // b hides behind a on camera 1's line of sight; c is masked out of camera 3's ROI.
  const Eigen::Vector3d a(0.004, -0.003, 0.002), c(-0.008, 0.006, -0.001);
  const Eigen::Vector3d ray = (a - rig.truth[0].Centre()).normalized();
  const Eigen::Vector3d b = a + 0.006 * ray;
  const std::vector<Eigen::Vector3d> positions{a, b, c, {0.009, 0.009, 0.004}};
  auto v = RenderAndDetect(rig.truth, positions);
  ASSERT_EQ(v->frames[0].visible[1], 0);  // hidden in camera 1
  std::vector<cv::Mat> masks(3);
  masks[2] = cv::Mat(size, CV_8U, cv::Scalar(255));
  const Eigen::Vector2d qc = rig.truth[2].Project(c);
  cv::Mat roi = masks[2];
  roi(cv::Rect(static_cast<int>(qc.x()) - 4, static_cast<int>(qc.y()) - 4, 9, 9)).setTo(0);
  v->detected[2] = DetectParticles(v->frames[2].image, v->detection, cv::Mat(), masks[2]);
  CorrespondenceOptions strict;
  const auto only_triplets =
      Matcher(rig.pointers(), strict, masks).Match(v->detected, nullptr, v->views);
  // a and b share camera 1's only image: one triplet takes it, the other particle is lost.
  EXPECT_EQ(CountNear(only_triplets, a) + CountNear(only_triplets, b), 1);
  EXPECT_EQ(CountNear(only_triplets, c), 0);
  EXPECT_EQ(only_triplets.size(), 2u);
  CorrespondenceOptions pairs;
  pairs.keep_pairs = true;
  CorrespondenceStats stats;
  const auto with_pairs =
      Matcher(rig.pointers(), pairs, masks).Match(v->detected, &stats, v->views);
  EXPECT_EQ(CountNear(with_pairs, a), 1);
  EXPECT_EQ(CountNear(with_pairs, b), 1);
  EXPECT_EQ(CountNear(with_pairs, c), 1);
  EXPECT_EQ(with_pairs.size(), 4u);
  EXPECT_EQ(stats.pairs, 2);
  // A particle simply missing from camera 3 (no mask, nothing bright there) is not kept.
  v->detected[2] = DetectParticles(v->frames[2].image, v->detection);
  std::vector<Particle2D> without_c;
  for (const Particle2D& p : v->detected[2]) {
    if ((Eigen::Vector2d(p.x, p.y) - qc).norm() > 2) without_c.push_back(p);
  }
  v->detected[2] = without_c;
  cv::Mat blank = v->frames[2].image.clone();
  blank(cv::Rect(static_cast<int>(qc.x()) - 4, static_cast<int>(qc.y()) - 4, 9, 9)).setTo(10);
  v->views[2].image = &blank;
  const auto unexplained = Matcher(rig.pointers(), pairs).Match(v->detected, nullptr, v->views);
  EXPECT_EQ(CountNear(unexplained, c), 0);
}

// Particles above the highest plate (a bed heaped to the rim of the chute): the volume margin
// takes them in, lines of sight included, not only the acceptance of their triangulations.
TEST(Correspondence, AVolumeMarginReachesParticlesBeyondThePlates) {
  const cv::Size size(256, 256);
  const Rig rig = MakeRig(kLo, kHi, size);  // calibrated up to z = 10 mm
  const std::vector<Eigen::Vector3d> positions{{0.005, 0.004, 0.014},
                                               {-0.006, 0.002, 0.014},
                                               {0.002, -0.007, 0.0135},
                                               {-0.004, -0.005, 0.0145}};
  auto v = RenderAndDetect(rig.truth, positions);
  const CorrespondenceOptions plain;
  const auto without = Matcher(rig.pointers(), plain).Match(v->detected, nullptr, v->views);
  CorrespondenceOptions grown;
  grown.volume_margin_m = 0.006;
  const auto with = Matcher(rig.pointers(), grown).Match(v->detected, nullptr, v->views);
  for (const Eigen::Vector3d& p : positions) {
    EXPECT_EQ(CountNear(without, p, 5e-4), 0);
    EXPECT_EQ(CountNear(with, p, 5e-4), 1) << p.transpose();
  }
  EXPECT_EQ(with.size(), positions.size());
}

TEST(Correspondence, NearParallelLinesOfSightAndForeignRigs) {
  const cv::Size size(256, 256);
  const Eigen::Vector3d centre = 0.5 * (kLo + kHi);
  // Cameras 2 and 3 look along almost the same direction (1 degree apart); camera 1 does not.
  std::vector<synth::PinholeCamera> cams(3);
  cams[0] = synth::PinholeCamera::LookAt(centre + Eigen::Vector3d(0.12, 0, 0.28), centre,
                                         Eigen::Vector3d::UnitY(), 1700, size);
  cams[1] = synth::PinholeCamera::LookAt(centre + Eigen::Vector3d(-0.12, 0, 0.28), centre,
                                         Eigen::Vector3d::UnitY(), 1700, size);
  const double t = 1.0 * std::numbers::pi / 180;
  cams[2] = synth::PinholeCamera::LookAt(
      centre + 0.3046 * Eigen::Vector3d(-std::sin(0.405 + t), 0, std::cos(0.405 + t)), centre,
      Eigen::Vector3d::UnitY(), 1700, size);
  for (int c = 0; c < 3; ++c) cams[c].name = "cam" + std::to_string(c + 1);
  Rig rig;
  rig.truth = cams;
  for (const auto& cam : cams) {
    rig.models.push_back(testing::FitModel(cam, kLo - Eigen::Vector3d::Constant(0.002),
                                           kHi + Eigen::Vector3d::Constant(0.002)));
  }
  std::vector<Eigen::Vector3d> positions;
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> u(0, 1);
  for (int i = 0; i < 60; ++i) {
    positions.push_back(kLo + (kHi - kLo).cwiseProduct(Eigen::Vector3d(u(rng), u(rng), u(rng))));
  }
  auto v = RenderAndDetect(cams, positions);
  CorrespondenceOptions o;
  o.keep_pairs = true;
  CorrespondenceStats stats;
  const auto matches = Matcher(rig.pointers(), o).Match(v->detected, &stats, v->views);
  int found = 0;
  for (const auto& p : positions) found += CountNear(matches, p, 3e-4) == 1;
  EXPECT_GE(found, 57);
  for (const Match3D& m : matches) {
    // No pair from the two near-parallel cameras: its depth would be unresolved.
    EXPECT_FALSE(m.camera_count == 2 && m.particle[0] < 0) << "pair from cameras 2 and 3";
  }
  // All three near-parallel: refused.
  std::vector<synth::PinholeCamera> parallel(3, cams[1]);
  parallel[1] = cams[2];
  parallel[2] = cams[2];
  parallel[2].translation_camera_from_world += Eigen::Vector3d(0.001, 0, 0);
  std::vector<std::unique_ptr<calibration::CameraModel>> pm;
  std::vector<const calibration::CameraModel*> pp;
  for (int c = 0; c < 3; ++c) {
    pm.push_back(testing::FitModel(parallel[c], kLo, kHi));
    pp.push_back(pm.back().get());
  }
  EXPECT_THROW(Matcher(pp, o), InputError);
  // A camera calibrated for another rig's volume: refused, naming the camera.
  auto foreign = testing::FitModel(cams[2], kLo + Eigen::Vector3d(0.1, 0, 0),
                                   kHi + Eigen::Vector3d(0.1, 0, 0));
  foreign->set_name("other_rig.yaml");
  std::vector<const calibration::CameraModel*> mixed{rig.models[0].get(), rig.models[1].get(),
                                                     foreign.get()};
  try {
    Matcher(mixed, o);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("other_rig.yaml"), std::string::npos) << e.what();
  }
  // Empty frames give no matches and no error.
  const std::array<std::vector<Particle2D>, 3> none;
  EXPECT_TRUE(Matcher(rig.pointers(), o).Match(none).empty());
}

// Issue 35's fragments: particle images wider than the subtraction's model (0.64-0.96 px against
// 0.55 px) leave rings around them in the residuals, which detection finds about 1.7 px from the
// images and matches in two cameras: true particles found twice. The fragment check
// (ipr_fragment_intensity) removes them by their light; without it the ghosts are 1.3 %.
TEST(Correspondence, FragmentsOfAnImperfectSubtractionAreRemovedByTheirLight) {
  const cv::Size size(256, 256);
  const Rig rig = MakeRig(kLo, kHi, size);
  synth::TracerImageOptions images = TestImages();
  images.sigma_px = 0.8;
  images.sigma_spread = 0.2;
  auto run = [&](double share) {
    double yield = 0, ghosts = 0;
    const std::array<std::uint64_t, 4> seeds{31, 32, 33, 34};
    for (std::uint64_t seed : seeds) {
      const Scene scene =
          MakeScene(rig, static_cast<int>(0.005 * size.area()), seed, false, images);
      CorrespondenceOptions options;
      options.keep_pairs = true;
      options.ipr_passes = 4;
      options.particle_sigma_px = 0.55;
      options.ipr_fragment_intensity = share;
      const std::vector<Match3D> matches =
          Matcher(rig.pointers(), options).Match(scene.detected, nullptr, scene.views);
      const Score score = Evaluate(scene, matches, 1.5e-4, size);
      yield += score.yield_all / seeds.size();
      ghosts += score.ghosts / seeds.size();
    }
    return std::pair(yield, ghosts);
  };
  const auto [yield_off, ghosts_off] = run(0);
  const auto [yield, ghosts] = run(CorrespondenceOptions{}.ipr_fragment_intensity);
  std::printf("fragment check off: yield %.4f, ghosts %.4f; on: yield %.4f, ghosts %.4f\n",
              yield_off, ghosts_off, yield, ghosts);
  EXPECT_GT(ghosts_off, 0.006);  // the case makes fragments (measured 0.0130)
  EXPECT_LE(ghosts, 0.006);      // measured 0.0032
  EXPECT_GE(yield, 0.99);        // measured 0.9953 (0.9977 without the check)
}

}  // namespace
}  // namespace chutelab::ptv
