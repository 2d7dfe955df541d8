// Real data (issue 5): our correspondence and triangulation on the MyPTV example's seven
// experimental frames, against MyPTV's own matched particles (`particles_committed`).
//
// Cameras are fitted to MyPTV's `camN_cal_points` exactly as tests/calibration/myptv_test.cpp
// does. The target covers only Z in [-12, 0] mm while MyPTV's particles span Z = -52 ... +41 mm,
// so most particles lie far outside the calibrated depth: the search volume is widened to
// X, Y in [-5, 75] mm (MyPTV's matching ROI is 0-70) and Z in [-60, 50] mm, and the models
// extrapolate. A pinhole with distortion extrapolates physically; the Soloff polynomial (Z order
// 2) does not, which is the main systematic gap measured here (bench/RESULTS.md).
//
// MyPTV stores blobs as `row col size_row size_col area frame`, i.e. (y, x) first: projecting
// MyPTV's 3-D points with our cameras lands on (column 2, column 1) within a fraction of a pixel
// and hundreds of pixels away from (column 1, column 2) (checked below). Blob indices in
// `particles_committed` count from 0 within each frame.
#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "chutelab/calibration/fit.h"
#include "chutelab/calibration/pinhole_fit.h"
#include "chutelab/core/text_table.h"
#include "chutelab/ptv/correspondence.h"
#include "chutelab/ptv/settings.h"
#include "require.h"

namespace chutelab::ptv {
namespace {

using calibration::CalibrationPoint;
using calibration::CameraModel;

constexpr int kFrames = 7;
constexpr double kCalibratedZMinMm = -12, kCalibratedZMaxMm = 0;

std::string MyptvDir() { return std::string(CHUTELAB_SHARED_DIR) + "/ptv_ref/myptv_example"; }

std::vector<CalibrationPoint> ReadPointsMm(const std::string& path) {
  std::vector<CalibrationPoint> points;
  for (const auto& row : ReadNumericTable(path, 5).rows) {
    points.push_back({{row[0], row[1]}, 1e-3 * Eigen::Vector3d(row[2], row[3], row[4])});
  }
  return points;
}

enum class Model { kSoloff, kPinhole };

// Our three cameras fitted to MyPTV's calibration points, search volume widened (see top).
std::vector<std::unique_ptr<CameraModel>> FitCameras(Model kind) {
  std::vector<std::unique_ptr<CameraModel>> cameras;
  for (int c = 1; c <= 3; ++c) {
    const auto points = ReadPointsMm(MyptvDir() + "/cam" + std::to_string(c) + "_cal_points");
    std::unique_ptr<CameraModel> model;
    if (kind == Model::kSoloff) {
      model = calibration::FitSoloff(points, {1280, 1024}, {});
    } else {
      model = calibration::FitPinhole(points, {1280, 1024}, {});
    }
    model->set_name("cam" + std::to_string(c));
    model->set_volume({1e-3 * Eigen::Vector3d(-5, -5, -60), 1e-3 * Eigen::Vector3d(75, 75, 50)});
    cameras.push_back(std::move(model));
  }
  return cameras;
}

// blobs[camera][frame] = image positions (x = column, y = row), in file order.
using Blobs = std::array<std::vector<std::vector<Eigen::Vector2d>>, 3>;

Blobs ReadBlobs(bool row_first) {
  Blobs blobs;
  for (int c = 0; c < 3; ++c) {
    blobs[c].resize(kFrames);
    for (const auto& row :
         ReadNumericTable(MyptvDir() + "/blobs_cam" + std::to_string(c + 1), 6).rows) {
      const int frame = static_cast<int>(row[5]);
      EXPECT_TRUE(frame >= 0 && frame < kFrames) << "frame " << frame;
      if (frame < 0 || frame >= kFrames) continue;
      blobs[c][frame].push_back(row_first ? Eigen::Vector2d(row[1], row[0])
                                          : Eigen::Vector2d(row[0], row[1]));
    }
  }
  return blobs;
}

struct Reference {
  Eigen::Vector3d world_mm;
  std::array<int, 3> blob;
  double error_mm;  // MyPTV's ray-crossing error: mean closest distance of the camera pairs' rays
  int frame;
};

std::vector<Reference> ReadReference() {
  std::vector<Reference> refs;
  for (const auto& row : ReadNumericTable(MyptvDir() + "/particles_committed", 8).rows) {
    refs.push_back({{row[0], row[1], row[2]},
                    {static_cast<int>(row[3]), static_cast<int>(row[4]), static_cast<int>(row[5])},
                    row[6],
                    static_cast<int>(row[7])});
  }
  return refs;
}

bool InCalibratedDepth(const Reference& r) {
  return r.world_mm.z() >= kCalibratedZMinMm - 0.5 && r.world_mm.z() <= kCalibratedZMaxMm + 0.5;
}

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return -1;
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const std::size_t i = static_cast<std::size_t>(pos);
  if (i + 1 >= v.size()) return v.back();
  return v[i] + (pos - static_cast<double>(i)) * (v[i + 1] - v[i]);
}

// MyPTV's error measure for our point: the local line of sight of each camera through its blob
// (near `world`: one Gauss-Newton step onto the pixel, direction = null space of the Jacobian),
// and the mean over camera pairs of the closest distance between the two lines (m).
double RayCrossingError(std::span<const CameraModel* const> cameras,
                        std::span<const Eigen::Vector2d> pixels, const Eigen::Vector3d& world) {
  std::array<Eigen::Vector3d, 3> point, direction;
  for (int c = 0; c < 3; ++c) {
    Eigen::Matrix<double, 2, 3> j;
    const Eigen::Vector2d px = cameras[c]->ProjectWithJacobian(world, &j);
    point[c] = world + j.completeOrthogonalDecomposition().solve(pixels[c] - px);
    direction[c] = j.row(0).transpose().cross(j.row(1).transpose()).normalized();
  }
  double sum = 0;
  for (int a = 0; a < 3; ++a) {
    for (int b = a + 1; b < 3; ++b) {
      const Eigen::Vector3d n = direction[a].cross(direction[b]).normalized();
      sum += std::abs((point[b] - point[a]).dot(n));
    }
  }
  return sum / 3;
}

struct Comparison {
  int ours = 0;           // our 3-D particles, all frames
  int reference = 0;      // MyPTV's
  int same_triplet = 0;   // MyPTV particles we reproduce with the same three blobs
  int within = 0;         // same triplet, or else our nearest unmatched particle within 0.5 mm
  int added = 0;          // ours matched to no MyPTV particle
  int in_depth = 0;       // MyPTV particles inside the calibrated depth
  int in_depth_same = 0;  // of those, reproduced with the same triplet
  std::vector<double> distance_mm, distance_in_depth_mm;   // matched pairs
  std::vector<double> residual_px;                         // ours, matched
  std::vector<double> our_crossing_mm, their_crossing_mm;  // matched
  double match_s = 0;
  void Print(const char* label) const {
    std::printf(
        "%s: ours %d, MyPTV %d; same triplet %d (%.1f %%), within 0.5 mm %d (%.1f %%), added %d; "
        "distance median %.3f p95 %.3f mm; in calibrated depth %d/%d same, median %.3f mm; "
        "our residual median %.3f p95 %.3f px; ray crossing ours median %.4f p95 %.4f mm, "
        "MyPTV median %.4f p95 %.4f mm; matching %.3f s\n",
        label, ours, reference, same_triplet, 100.0 * same_triplet / reference, within,
        100.0 * within / reference, added, Quantile(distance_mm, 0.5), Quantile(distance_mm, 0.95),
        in_depth_same, in_depth, Quantile(distance_in_depth_mm, 0.5), Quantile(residual_px, 0.5),
        Quantile(residual_px, 0.95), Quantile(our_crossing_mm, 0.5),
        Quantile(our_crossing_mm, 0.95), Quantile(their_crossing_mm, 0.5),
        Quantile(their_crossing_mm, 0.95), match_s);
  }
};

Comparison Compare(const std::vector<std::unique_ptr<CameraModel>>& cameras,
                   const CorrespondenceOptions& options) {
  const Blobs blobs = ReadBlobs(true);
  const std::vector<Reference> refs = ReadReference();
  std::vector<const CameraModel*> pointers;
  for (const auto& c : cameras) pointers.push_back(c.get());
  const Matcher matcher(pointers, options);
  Comparison out;
  out.reference = static_cast<int>(refs.size());
  for (int f = 0; f < kFrames; ++f) {
    std::array<std::vector<Particle2D>, 3> particles;
    for (int c = 0; c < 3; ++c) {
      for (const Eigen::Vector2d& b : blobs[c][f]) {
        Particle2D p;
        p.x = static_cast<float>(b.x());
        p.y = static_cast<float>(b.y());
        particles[c].push_back(p);
      }
    }
    const auto start = std::chrono::steady_clock::now();
    const std::vector<Match3D> matches = matcher.Match(particles);
    out.match_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    out.ours += static_cast<int>(matches.size());
    std::vector<char> taken(matches.size(), 0);
    for (const Reference& r : refs) {
      if (r.frame != f) continue;
      const bool in_depth = InCalibratedDepth(r);
      out.in_depth += in_depth;
      int best = -1;
      double best_mm = 0.5;
      for (std::size_t k = 0; k < matches.size(); ++k) {
        if (matches[k].particle == r.blob) best = static_cast<int>(k);
      }
      if (best >= 0) {
        ++out.same_triplet;
        out.in_depth_same += in_depth;
      } else {
        for (std::size_t k = 0; k < matches.size(); ++k) {
          const double d = (1e3 * matches[k].world - r.world_mm).norm();
          if (!taken[k] && d < best_mm) {
            best_mm = d;
            best = static_cast<int>(k);
          }
        }
      }
      if (best < 0) continue;
      const Match3D& m = matches[best];
      taken[best] = 1;
      ++out.within;
      const double d = (1e3 * m.world - r.world_mm).norm();
      out.distance_mm.push_back(d);
      if (in_depth) out.distance_in_depth_mm.push_back(d);
      out.residual_px.push_back(m.residual_px);
      std::array<Eigen::Vector2d, 3> px;
      for (int c = 0; c < 3; ++c) px[c] = blobs[c][f].at(m.particle[c]);
      out.our_crossing_mm.push_back(1e3 * RayCrossingError(pointers, px, m.world));
      out.their_crossing_mm.push_back(r.error_mm);
    }
    for (char t : taken) out.added += !t;
  }
  return out;
}

bool HaveData() { return std::filesystem::exists(MyptvDir() + "/particles_committed"); }

// Which blob columns are x and y: MyPTV's points projected with our Soloff cameras, inside the
// calibrated depth (no extrapolation), against the blob each names.
TEST(MyptvFrame, BlobColumnsAreRowThenColumn) {
  CHUTELAB_REQUIRE(HaveData(), MyptvDir());
  const auto cameras = FitCameras(Model::kSoloff);
  const std::vector<Reference> refs = ReadReference();
  std::array<std::vector<double>, 2> miss;  // [0]: (col 2, col 1) as (x, y); [1]: as written
  for (int row_first = 0; row_first < 2; ++row_first) {
    const Blobs blobs = ReadBlobs(row_first == 1);
    for (const Reference& r : refs) {
      if (!InCalibratedDepth(r)) continue;
      for (int c = 0; c < 3; ++c) {
        const Eigen::Vector2d q = cameras[c]->Project(1e-3 * r.world_mm);
        miss[1 - row_first].push_back((q - blobs[c].at(r.frame).at(r.blob[c])).norm());
      }
    }
  }
  std::printf(
      "projected MyPTV points (calibrated depth, %zu images): median miss %.3f px with "
      "blobs read (row, col), %.1f px read (x, y)\n",
      miss[0].size(), Quantile(miss[0], 0.5), Quantile(miss[1], 0.5));
  ASSERT_GE(miss[0].size(), 90u);
  EXPECT_LE(Quantile(miss[0], 0.5), 0.6);    // measured 0.36 px
  EXPECT_GE(Quantile(miss[1], 0.5), 100.0);  // measured 359 px
}

// Pinhole models with distortion (extrapolate physically over the 90 mm depth), a 1 px epipolar
// band and a 0.5 px residual: MyPTV's correspondences are reproduced.
TEST(MyptvFrame, PinholeReproducesCommittedParticles) {
  CHUTELAB_REQUIRE(HaveData(), MyptvDir());
  CorrespondenceOptions options;
  options.tolerance_px = 1.0;
  options.max_residual_px = 0.5;
  const Comparison r = Compare(FitCameras(Model::kPinhole), options);
  r.Print("pinhole k1k2p1p2, tolerance 1 px, residual 0.5 px");
  ASSERT_EQ(r.reference, 281);
  // Measured: 272 same triplet (96.8 %), 9 added (3.2 %), median 0.185 mm, p95 0.507 mm,
  // 38/38 in calibrated depth with median 0.033 mm, residual p95 0.41 px.
  EXPECT_GE(r.same_triplet, 0.93 * r.reference);
  EXPECT_LE(r.added, 0.05 * r.reference);
  EXPECT_LE(Quantile(r.distance_mm, 0.5), 0.25);
  EXPECT_LE(Quantile(r.distance_mm, 0.95), 0.65);
  EXPECT_GE(r.in_depth_same, r.in_depth - 1);
  EXPECT_LE(Quantile(r.distance_in_depth_mm, 0.5), 0.06);
  EXPECT_LE(Quantile(r.residual_px, 0.95), 0.45);
  // Our rays cross more tightly than MyPTV's (its calibration RMS is 1.4-1.9 times ours).
  EXPECT_LT(Quantile(r.our_crossing_mm, 0.5), Quantile(r.their_crossing_mm, 0.5));
  // The default options (0.5 px band) keep fewer: the band, not the residual, limits them.
  const Comparison d = Compare(FitCameras(Model::kPinhole), CorrespondenceOptions{});
  d.Print("pinhole k1k2p1p2, default options");
  EXPECT_GE(d.same_triplet, 0.62 * d.reference);  // measured 195 (69.4 %)
  EXPECT_LE(d.added, 0.02 * d.reference);         // measured 2
}

// The default Soloff 3-3-2 models agree with MyPTV inside the calibrated depth; beyond it their
// Z^2 extrapolation departs from MyPTV's pinhole-type (Tsai) model by px, so fewer of the
// deep particles pass the band.
TEST(MyptvFrame, SoloffAgreesInsideCalibratedDepth) {
  CHUTELAB_REQUIRE(HaveData(), MyptvDir());
  CorrespondenceOptions options;
  options.tolerance_px = 1.0;
  options.max_residual_px = 0.5;
  const auto cameras = FitCameras(Model::kSoloff);
  const Comparison r = Compare(cameras, options);
  r.Print("soloff 3-3-2, tolerance 1 px, residual 0.5 px");
  ASSERT_GE(r.in_depth, 30);
  // Measured: 38/38 in calibrated depth, median 0.067 mm; overall 181 (64.4 %), 0 added.
  EXPECT_GE(r.in_depth_same, r.in_depth - 1);
  EXPECT_LE(Quantile(r.distance_in_depth_mm, 0.5), 0.10);
  EXPECT_GE(r.same_triplet, 0.55 * r.reference);
  EXPECT_LE(r.added, 0.02 * r.reference);
  const Comparison d = Compare(cameras, CorrespondenceOptions{});
  d.Print("soloff 3-3-2, default options");
  EXPECT_GE(d.same_triplet, 0.35 * d.reference);  // measured 113 (40.2 %)
}

// Issue 14: the settings `chutelab ptv` chooses from the data (settings.h), measured here on
// MyPTV's blobs (density, band ambiguity and triplet residuals of a probe matching, calibration
// RMS), reproduce >= 95 % of MyPTV's committed particles; the fixed 0.5 px band did 69 %.
TEST(MyptvFrame, SettingsChosenFromTheDataReproduceCommittedParticles) {
  CHUTELAB_REQUIRE(HaveData(), MyptvDir());
  const auto cameras = FitCameras(Model::kPinhole);
  std::vector<const CameraModel*> pointers;
  for (const auto& c : cameras) pointers.push_back(c.get());
  const Blobs blobs = ReadBlobs(true);
  std::vector<std::array<std::vector<Particle2D>, 3>> sample(kFrames);
  for (int f = 0; f < kFrames; ++f) {
    for (int c = 0; c < 3; ++c) {
      for (const Eigen::Vector2d& b : blobs[c][f]) {
        Particle2D p;
        p.x = static_cast<float>(b.x());
        p.y = static_cast<float>(b.y());
        sample[f][c].push_back(p);
      }
    }
  }
  SceneMeasurement m;
  MeasureDetections(sample, {1280, 1024}, &m);
  MeasureMatching(pointers, sample, &m);
  CorrespondenceOptions options;
  std::vector<ChosenSetting> log;
  ChooseMatching(m, {}, &options, &log);
  std::printf("measured: %s\n", m.BriefReport().c_str());
  for (const ChosenSetting& s : log) {
    std::printf("  chose %s = %s (%s)\n", s.key.c_str(), s.value.c_str(), s.why.c_str());
  }
  const Comparison r = Compare(cameras, options);
  r.Print("pinhole k1k2p1p2, settings chosen from the data");
  ASSERT_EQ(r.reference, 281);
  EXPECT_GE(r.same_triplet, 0.95 * r.reference) << "measured " << r.same_triplet;
  EXPECT_LE(r.added, 0.05 * r.reference) << "measured " << r.added;
  EXPECT_LE(Quantile(r.distance_mm, 0.5), 0.25);
}

}  // namespace
}  // namespace chutelab::ptv
