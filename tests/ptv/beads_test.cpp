// Coloured tracer beads in a packed bed (issue 29): every bead rendered as a shaded sphere,
// blue tracers among clear beads, three tilted cameras; colours fitted to the frames, tracers
// found by their outlines, centres from the silhouettes, and the blob-centroid baseline beside.
#include "chutelab/ptv/beads.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <limits>
#include <map>
#include <random>

#include "bead_scene.h"
#include "chutelab/calibration/camera_model.h"
#include "chutelab/core/error.h"
#include "chutelab/ptv/correspondence.h"
#include "chutelab/synth/scene_renderer.h"
#include "ptv_test_util.h"

namespace chutelab::ptv {
namespace {

constexpr double kDiameter = testing::kBeadDiameter;
constexpr double kRadius = 0.5 * kDiameter;

synth::SceneRenderOptions LabLook() { return testing::LabLook(); }

struct Scene {
  testing::Rig rig;
  std::vector<synth::Sphere> beads;
  std::vector<cv::Mat> frames;                                     // one per camera
  std::vector<std::map<std::int64_t, synth::VisibleSphere>> seen;  // per camera, by id
  double top_z = 0;
};

Scene MakeScene(const synth::SceneRenderOptions& look, std::uint32_t seed) {
  Scene scene;
  scene.beads = testing::PackedBed(0.1, 0.75, 0.028, 4, seed, &scene.top_z);
  const Eigen::Vector3d lo(-0.03, -0.03, 0), hi(0.03, 0.03, scene.top_z + kDiameter);
  scene.rig = testing::MakeRig(lo, hi, {360, 360}, 0.3, 1700);
  for (const synth::PinholeCamera& camera : scene.rig.truth) {
    std::vector<synth::VisibleSphere> visible;
    scene.frames.push_back(synth::SceneRenderer(camera, look).Render(scene.beads, &visible, seed));
    std::map<std::int64_t, synth::VisibleSphere> by_id;
    for (const auto& v : visible) by_id[v.id] = v;
    scene.seen.push_back(std::move(by_id));
  }
  return scene;
}

TEST(TracerBeads, ColoursFittedToTheFramesAreTheRenderedOnes) {
  const Scene scene = MakeScene(LabLook(), 3);
  const BeadColours fitted = FitBeadColours(scene.frames, {});
  const BeadColours truth = BeadColoursFromRgb(LabLook().bead_rgb, LabLook().tracer_rgb);
  std::printf("fitted: %s\ntruth:  %s\n", fitted.Describe().c_str(), truth.Describe().c_str());
  EXPECT_GT(fitted.bulk.dot(truth.bulk), std::cos(1.0 * M_PI / 180));
  // The signal's axis is what detection uses; the tracer's colour itself comes out a few degrees
  // paler (noise on its dark channel).
  EXPECT_GT(fitted.axis.dot(truth.axis), std::cos(2.0 * M_PI / 180));
  EXPECT_NEAR(fitted.contrast, truth.contrast, 0.1 * truth.contrast);
  EXPECT_GT(fitted.tracer.dot(truth.tracer), std::cos(4.0 * M_PI / 180));
  EXPECT_GT(fitted.tracer_pixel_share, 0.02);
  EXPECT_LT(fitted.tracer_pixel_share, 0.2);
  // A frame of one colour has no tracers to fit.
  const std::vector<cv::Mat> grey_bed{cv::Mat(64, 64, CV_8UC3, cv::Scalar(150, 150, 150))};
  EXPECT_THROW(FitBeadColours(grey_bed, {}), InputError);
  const std::vector<cv::Mat> mono{cv::Mat(64, 64, CV_8UC1, cv::Scalar(150))};
  EXPECT_THROW(FitBeadColours(mono, {}), InputError);
  EXPECT_THROW(BeadColoursFromRgb({0.5, 0.5, 0.5}, {0.6, 0.6, 0.6}), InputError);
}

// The tracers a camera sees well (at least half the disc, inside the image) against the bead
// images found in it.
struct Score2D {
  int truth = 0, found = 0, ghosts = 0, detections = 0;
  double circle_sq = 0, centroid_sq = 0;
};

Score2D Score(const Scene& scene, int camera, const std::vector<BeadImage>& found) {
  Score2D score;
  score.detections = static_cast<int>(found.size());
  std::vector<char> matched(found.size(), 0);
  for (const auto& [id, seen] : scene.seen[static_cast<std::size_t>(camera)]) {
    if (!seen.tracer) continue;
    const bool well_seen = seen.visible_share >= 0.5;
    int best = -1;
    double best_d = 0.5 * 8.5;
    for (std::size_t k = 0; k < found.size(); ++k) {
      const double d = (found[k].centre - seen.pixel).norm();
      if (d < best_d) {
        best_d = d;
        best = static_cast<int>(k);
      }
    }
    if (best >= 0) matched[static_cast<std::size_t>(best)] = 1;
    if (!well_seen) continue;
    ++score.truth;
    if (best < 0) continue;
    ++score.found;
    score.circle_sq += (found[static_cast<std::size_t>(best)].centre - seen.pixel).squaredNorm();
    score.centroid_sq +=
        (found[static_cast<std::size_t>(best)].blob_centroid - seen.pixel).squaredNorm();
  }
  for (const char m : matched) score.ghosts += m ? 0 : 1;
  return score;
}

TEST(TracerBeads, OutlinesFindTheWellSeenTracersAndCentreThemBetterThanBlobCentroids) {
  const Scene scene = MakeScene(LabLook(), 3);
  const BeadColours colours = FitBeadColours(scene.frames, {});
  Score2D total;
  for (int c = 0; c < 3; ++c) {
    BeadDetectionStats stats;
    const auto found =
        DetectTracerBeads(scene.frames[static_cast<std::size_t>(c)], colours, {}, &stats);
    const Score2D s = Score(scene, c, found);
    std::printf(
        "cam%d: noise %.2f, radius %.2f px, %d blobs, %d tracers well seen, %d found, %d "
        "detections, %d ghosts; centre RMS %.3f px (outline), %.3f px (blob centroid)\n",
        c + 1, stats.noise, stats.radius_px, stats.blobs, s.truth, s.found, s.detections, s.ghosts,
        std::sqrt(s.circle_sq / s.found), std::sqrt(s.centroid_sq / s.found));
    total.truth += s.truth;
    total.found += s.found;
    total.ghosts += s.ghosts;
    total.detections += s.detections;
    total.circle_sq += s.circle_sq;
    total.centroid_sq += s.centroid_sq;
  }
  ASSERT_GT(total.truth, 40);
  EXPECT_GE(total.found, 0.95 * total.truth);
  // In one camera a ghost is a circle on no tracer (short arcs, from 0.2 of the perimeter, are
  // kept for the match); the three-camera match removes them (3-D ghosts: the next test).
  EXPECT_LE(total.ghosts, 0.1 * total.detections);
  const double circle_rms = std::sqrt(total.circle_sq / total.found);
  const double centroid_rms = std::sqrt(total.centroid_sq / total.found);
  EXPECT_LT(circle_rms, 0.5 * centroid_rms);
}

// Tracers found in 3-D: circles matched across the three cameras (the PTV matcher on the circle
// centres), then the sphere fitted to their outlines; the blob centroids of the same images
// triangulated as the baseline.
struct Score3D {
  int truth = 0, found = 0, points = 0, ghosts = 0;
  Eigen::Vector3d sphere_sum = Eigen::Vector3d::Zero(), centroid_sum = Eigen::Vector3d::Zero();
  double sphere_sq = 0, centroid_sq = 0;
  double offset_px = 0;  // outline offset fitted on the tracers seen whole
};

Score3D Reconstruct(const Scene& scene, const BeadColours& colours) {
  std::vector<std::vector<BeadImage>> found(3);
  std::vector<std::vector<Particle2D>> particles(3);
  for (std::size_t c = 0; c < 3; ++c) {
    found[c] = DetectTracerBeads(scene.frames[c], colours, {});
    for (const BeadImage& bead : found[c]) {
      Particle2D p;
      p.x = static_cast<float>(bead.centre.x());
      p.y = static_cast<float>(bead.centre.y());
      p.peak = p.intensity = bead.peak;
      p.area_px = 9;
      particles[c].push_back(p);
    }
  }
  CorrespondenceOptions match_options;
  match_options.tolerance_px = 1.5;
  match_options.max_residual_px = 1.5;
  const Matcher matcher(scene.rig.pointers(), match_options);
  const std::vector<Match3D> matches = matcher.Match(particles);
  const auto cameras = scene.rig.pointers();

  Score3D score;
  std::vector<const synth::Sphere*> truth;
  for (const synth::Sphere& bead : scene.beads) {
    if (!bead.tracer) continue;
    int well = 0;
    for (const auto& seen : scene.seen) {
      const auto it = seen.find(bead.id);
      well += it != seen.end() && it->second.visible_share >= 0.5 ? 1 : 0;
    }
    if (well >= 2) truth.push_back(&bead);
  }
  score.truth = static_cast<int>(truth.size());
  std::vector<char> taken(truth.size(), 0);
  // The outline offset, measured on the matches whose outlines are nearly whole in every view.
  std::vector<double> offsets;
  for (const Match3D& match : matches) {
    std::vector<std::vector<Eigen::Vector2d>> outlines(3);
    bool whole = true;
    for (std::size_t c = 0; c < 3; ++c) {
      if (match.particle[c] < 0) continue;
      const BeadImage& bead = found[c][static_cast<std::size_t>(match.particle[c])];
      outlines[c] = bead.outline;
      whole &= bead.arc_share >= 0.7;
    }
    if (whole) {
      offsets.push_back(FitSphereCentre(cameras, outlines, kRadius, match.world,
                                        std::numeric_limits<double>::quiet_NaN())
                            .offset_px);
    }
  }
  std::sort(offsets.begin(), offsets.end());
  score.offset_px = offsets.empty() ? 1e9 : offsets[offsets.size() / 2];
  std::printf("outline offset %.3f px (median of %zu whole tracers)\n", score.offset_px,
              offsets.size());
  for (const Match3D& match : matches) {
    std::vector<std::vector<Eigen::Vector2d>> outlines(3);
    std::vector<Eigen::Vector2d> centroids;
    std::vector<const calibration::CameraModel*> used;
    for (std::size_t c = 0; c < 3; ++c) {
      if (match.particle[c] < 0) continue;
      const BeadImage& bead = found[c][static_cast<std::size_t>(match.particle[c])];
      outlines[c] = bead.outline;
      centroids.push_back(bead.blob_centroid);
      used.push_back(cameras[c]);
    }
    const SphereFit sphere = FitSphereCentre(cameras, outlines, kRadius, match.world);
    const calibration::TriangulatedPoint centroid = calibration::Triangulate(used, centroids);
    ++score.points;
    // The nearest tracer at all (a point on a poorly seen tracer is not a ghost), and whether it
    // is one of those the bound counts.
    double nearest = 1e9;
    const synth::Sphere* on = nullptr;
    for (const synth::Sphere& bead : scene.beads) {
      const double d = (bead.centre - sphere.centre).norm();
      if (bead.tracer && d < nearest) {
        nearest = d;
        on = &bead;
      }
    }
    if (nearest > 0.5 * kDiameter) {
      ++score.ghosts;
      continue;
    }
    const auto it = std::find(truth.begin(), truth.end(), on);
    if (it == truth.end() || taken[static_cast<std::size_t>(it - truth.begin())]) continue;
    taken[static_cast<std::size_t>(it - truth.begin())] = 1;
    ++score.found;
    const Eigen::Vector3d e_sphere = sphere.centre - on->centre;
    const Eigen::Vector3d e_centroid = centroid.world - on->centre;
    score.sphere_sum += e_sphere;
    score.centroid_sum += e_centroid;
    score.sphere_sq += e_sphere.squaredNorm();
    score.centroid_sq += e_centroid.squaredNorm();
  }
  return score;
}

TEST(TracerBeads, SphereCentresFromOutlinesMeetTheIssueBoundsAndRemoveTheCentroidBias) {
  const Scene scene = MakeScene(LabLook(), 3);
  const BeadColours colours = FitBeadColours(scene.frames, {});
  const Score3D s = Reconstruct(scene, colours);
  const double sphere_rms = std::sqrt(s.sphere_sq / s.found);
  const double centroid_rms = std::sqrt(s.centroid_sq / s.found);
  const Eigen::Vector3d sphere_bias = s.sphere_sum / s.found;
  const Eigen::Vector3d centroid_bias = s.centroid_sum / s.found;
  std::printf(
      "3-D: %d tracers at least half seen by two cameras or more, %d found, %d points, %d "
      "ghosts\n  sphere fit: RMS %.3f mm (%.3f d), bias (%+.3f, %+.3f, %+.3f) mm\n  blob "
      "centroids: RMS %.3f mm (%.3f d), bias (%+.3f, %+.3f, %+.3f) mm\n",
      s.truth, s.found, s.points, s.ghosts, 1e3 * sphere_rms, sphere_rms / kDiameter,
      1e3 * sphere_bias.x(), 1e3 * sphere_bias.y(), 1e3 * sphere_bias.z(), 1e3 * centroid_rms,
      centroid_rms / kDiameter, 1e3 * centroid_bias.x(), 1e3 * centroid_bias.y(),
      1e3 * centroid_bias.z());
  ASSERT_GT(s.truth, 30);
  // The outlines lie on the silhouettes: a free offset fitted on whole tracers comes out ~0, so
  // the fits hold it at 0.
  EXPECT_LE(std::abs(s.offset_px), 0.1);
  EXPECT_GE(s.found, 0.95 * s.truth);
  EXPECT_LE(s.ghosts, 0.01 * s.points);
  EXPECT_LE(sphere_rms, 0.05 * kDiameter);
  // Along the bed's normal (Z): the bias the bed height inherits.
  EXPECT_LE(std::abs(sphere_bias.z()), 0.02 * kDiameter);
  EXPECT_LE(std::abs(sphere_bias.z()), 0.2 * std::abs(centroid_bias.z()));
}

// A tracer touching a bulk bead of the same brightness that differs from it only by `angle_deg`
// of colour, on a bed of bulk beads; one camera looking down.
struct ContrastCase {
  bool colours_found = false, tracer_found = false, bulk_reported = false;
  double error_px = 0;
};

ContrastCase TouchingPair(double angle_deg) {
  synth::SceneRenderOptions look = LabLook();
  const Eigen::Vector3d bulk = look.bead_rgb;
  const Eigen::Vector3d blue = Eigen::Vector3d::UnitZ() -
                               Eigen::Vector3d::UnitZ().dot(bulk.normalized()) * bulk.normalized();
  const double angle = angle_deg * M_PI / 180;
  look.tracer_rgb =
      bulk.norm() * (std::cos(angle) * bulk.normalized() + std::sin(angle) * blue.normalized());
  const synth::PinholeCamera camera = synth::PinholeCamera::LookAt(
      {0, 0, 0.3}, {0, 0, 0}, Eigen::Vector3d::UnitY(), 1700, {120, 90});
  std::vector<synth::Sphere> beads;
  for (int i = -3; i <= 3; ++i) {  // the bed below
    for (int j = -2; j <= 2; ++j) {
      synth::Sphere bead;
      bead.centre = {i * kDiameter + (j % 2 != 0 ? kRadius : 0), j * kDiameter * 0.87, -kDiameter};
      beads.push_back(bead);
    }
  }
  synth::Sphere tracer, neighbour;
  tracer.centre = {-kRadius, 0.0002, 0};
  tracer.tracer = true;
  neighbour.centre = {kRadius, -0.0002, 0};
  beads.push_back(tracer);
  beads.push_back(neighbour);
  const cv::Mat frame = synth::SceneRenderer(camera, look).Render(beads, nullptr, 7);
  ContrastCase result;
  BeadColours colours;
  try {
    colours = FitBeadColours(std::span(&frame, 1), {});
  } catch (const InputError&) {
    return result;  // no second colour in the frame: said so, nothing reported
  }
  result.colours_found = true;
  const Eigen::Vector2d at_tracer = camera.Project(tracer.centre);
  const Eigen::Vector2d at_neighbour = camera.Project(neighbour.centre);
  for (const BeadImage& bead : DetectTracerBeads(frame, colours, {})) {
    if ((bead.centre - at_tracer).norm() < 2) {
      result.tracer_found = true;
      result.error_px = (bead.centre - at_tracer).norm();
    } else if ((bead.centre - at_neighbour).norm() < 4) {
      result.bulk_reported = true;
    }
  }
  return result;
}

// The limit is the noise's: at 1 % sensor noise (2.5 counts) a tracer of ~150 counts needs
// sin(angle) x 150 above blob_snr (5) noise sigmas, 5 deg; found from 6 deg, and below it
// nothing is reported, the bulk bead never.
TEST(TracerBeads, ATracerBesideABulkBeadOfTheSameBrightnessDownToAStatedColourContrast) {
  for (const double angle : {1.0, 2.0, 3.0, 4.0, 6.0, 10.0, 20.0, 35.0}) {
    const ContrastCase c = TouchingPair(angle);
    std::printf("%4.0f deg: colours %s, tracer %s (%.2f px off), bulk bead %s\n", angle,
                c.colours_found ? "fitted" : "refused", c.tracer_found ? "found" : "missed",
                c.error_px, c.bulk_reported ? "REPORTED" : "not reported");
    EXPECT_FALSE(c.bulk_reported) << angle << " deg";
    if (angle >= 6) {
      EXPECT_TRUE(c.tracer_found) << angle << " deg";
      EXPECT_LE(c.error_px, 0.5) << angle << " deg";
    }
  }
}

TEST(TracerBeads, EmptySaturatedAndWrongFramesGiveNothingOrAClearError) {
  const BeadColours colours = BeadColoursFromRgb(LabLook().bead_rgb, LabLook().tracer_rgb);
  for (const double level : {0.0, 255.0}) {  // black, and saturated white
    const cv::Mat frame(60, 80, CV_8UC3, cv::Scalar::all(level));
    BeadDetectionStats stats;
    EXPECT_TRUE(DetectTracerBeads(frame, colours, {}, &stats).empty()) << level;
    EXPECT_EQ(stats.blobs, 0) << level;
  }
  // A frame of bulk beads only, noisy: no tracer, no ghost.
  synth::SceneRenderOptions look = LabLook();
  std::vector<synth::Sphere> bulk;
  for (int i = -4; i <= 4; ++i) {
    synth::Sphere bead;
    bead.centre = {i * kDiameter, 0, 0};
    bulk.push_back(bead);
  }
  const synth::PinholeCamera camera = synth::PinholeCamera::LookAt(
      {0, 0, 0.3}, {0, 0, 0}, Eigen::Vector3d::UnitY(), 1700, {200, 60});
  const cv::Mat plain = synth::SceneRenderer(camera, look).Render(bulk);
  EXPECT_TRUE(DetectTracerBeads(plain, colours, {}).empty());
  EXPECT_THROW(FitBeadColours(std::span(&plain, 1), {}), InputError);
  EXPECT_THROW(DetectTracerBeads(cv::Mat(60, 80, CV_8UC1), colours, {}), InputError);
  EXPECT_THROW(DetectTracerBeads(cv::Mat(), colours, {}), InputError);
  BeadDetectionOptions bad;
  bad.min_radius_px = 5;
  bad.max_radius_px = 4;
  EXPECT_THROW(DetectTracerBeads(plain, colours, bad), InputError);
  // A sphere fit without outline points stays at its start, unconverged.
  const testing::Rig rig = testing::MakeRig({-0.01, -0.01, 0}, {0.01, 0.01, 0.01}, {200, 200});
  const std::vector<std::vector<Eigen::Vector2d>> none(3);
  const SphereFit fit = FitSphereCentre(rig.pointers(), none, kRadius, {0, 0, 0.005});
  EXPECT_FALSE(fit.converged);
  EXPECT_EQ(fit.centre, Eigen::Vector3d(0, 0, 0.005));
}

// The bed's surface from its triplets: the median height of a cell's points, none with fewer
// than three; cells are squares of the given size, so points a cell apart do not mix.
TEST(BedSurface, MedianHeightPerCellAndNoneWithoutEvidence) {
  BedSurface surface(0.006);
  EXPECT_TRUE(std::isnan(surface.HeightAt(0.001, 0.001)));
  for (const double z : {0.020, 0.021, 0.022, 0.025}) surface.Add({0.001, 0.002, z});
  surface.Add({0.004, 0.005, 0.1});  // same cell: the median is robust to it
  EXPECT_DOUBLE_EQ(surface.HeightAt(0.005, 0.0001), 0.022);
  surface.Add({0.007, 0.001, 0.03});  // the next cell along x: two points only
  surface.Add({0.008, 0.002, 0.03});
  EXPECT_TRUE(std::isnan(surface.HeightAt(0.0075, 0.001)));
  surface.Add({std::nan(""), 0.0, 0.0});  // ignored
  EXPECT_TRUE(std::isnan(surface.HeightAt(std::nan(""), 0.0)));
}

// A pair is refused more than 2 d under the surface, behind a bead where the bed is unknown, and
// behind a bead more than 1 d above the surface (nothing there hides a tracer); kept otherwise.
TEST(BedSurface, RefusesPairsUnderTheBedAndBehindBeadsAboveIt) {
  constexpr double d = 0.003;
  BedSurface surface(0.006);
  for (const double z : {0.020, 0.021, 0.022}) surface.Add({0.001, 0.002, z});  // surface 21 mm
  const auto refused = [&](double z, bool behind) {
    return surface.RefusesPair({0.002, 0.003, z}, behind, 2 * d, d);
  };
  EXPECT_FALSE(refused(0.021, false));
  EXPECT_FALSE(refused(0.021, true));
  EXPECT_FALSE(refused(0.016, true));    // 1.7 d under: a tracer in the second layer
  EXPECT_TRUE(refused(0.014, false));    // 2.3 d under: hidden from every camera
  EXPECT_FALSE(refused(0.0235, true));   // 0.8 d above: the top layer's own roughness
  EXPECT_TRUE(refused(0.0245, true));    // 1.2 d above, "behind a bead": no bead is there
  EXPECT_FALSE(refused(0.0245, false));  // out of the third camera's view: kept
  // Where no triplet tells the bed, only the behind-a-bead explanation is refused.
  EXPECT_FALSE(surface.RefusesPair({0.05, 0.05, 0.0}, false, 2 * d, d));
  EXPECT_TRUE(surface.RefusesPair({0.05, 0.05, 0.0}, true, 2 * d, d));
}

}  // namespace
}  // namespace chutelab::ptv
