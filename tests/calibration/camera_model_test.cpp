#include "chutelab/calibration/camera_model.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "chutelab/calibration/fit.h"
#include "chutelab/calibration/pinhole.h"
#include "chutelab/calibration/pinhole_fit.h"
#include "chutelab/calibration/soloff.h"
#include "chutelab/core/error.h"
#include "test_util.h"

namespace chutelab::calibration {
namespace {

using testing::DistortedRig;
using testing::HeldOutPoints;
using testing::PlatePoints;

std::string TempPath(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("chutelab_cal_" + name)).string();
}

TEST(SoloffTerms, Default332HasTheStandard19Terms) {
  EXPECT_EQ(SoloffTerms({}).size(), 19u);
  EXPECT_EQ(SoloffTerms({1, 1, 0}).size(), 3u);
  EXPECT_EQ(SoloffTerms({3, 3, 3}).size(), 20u);
}

TEST(PinholeModel, MatchesTheSynthCameraAndItsJacobian) {
  const auto rig = DistortedRig();
  for (const auto& camera : rig) {
    const PinholeModel model(testing::ToParameters(camera));
    for (const auto& w : HeldOutPoints(rig, 20)) {
      EXPECT_LE((model.Project(w) - camera.Project(w)).norm(), 1e-9);
      Eigen::Matrix<double, 2, 3> numeric;
      for (int axis = 0; axis < 3; ++axis) {
        const Eigen::Vector3d h = 1e-7 * Eigen::Vector3d::Unit(axis);
        numeric.col(axis) = (camera.Project(w + h) - camera.Project(w - h)) / 2e-7;
      }
      EXPECT_LE((model.ProjectJacobian(w) - numeric).norm(), 1e-4 * numeric.norm());
    }
  }
}

TEST(SoloffModel, JacobianMatchesFiniteDifferences) {
  const auto rig = DistortedRig();
  const auto model = FitSoloff(PlatePoints(rig[0], 4), {1024, 1024}, {});
  for (const auto& w : HeldOutPoints(rig, 20)) {
    Eigen::Matrix<double, 2, 3> numeric;
    for (int axis = 0; axis < 3; ++axis) {
      const Eigen::Vector3d h = 1e-7 * Eigen::Vector3d::Unit(axis);
      numeric.col(axis) = (model->Project(w + h) - model->Project(w - h)) / 2e-7;
    }
    EXPECT_LE((model->ProjectJacobian(w) - numeric).norm(), 1e-5 * numeric.norm());
  }
}

// The unrolled evaluators (common orders) and the generic loop (others) agree with the design
// row, and their Jacobians with finite differences.
TEST(SoloffModel, EveryOrderAgreesWithItsDesignRowAndDerivatives) {
  const std::vector<SoloffOrders> all = {{3, 3, 2}, {2, 2, 1}, {2, 2, 2}, {3, 3, 1},
                                         {3, 3, 3}, {2, 3, 1}, {4, 4, 2}, {1, 1, 0}};
  for (const SoloffOrders& orders : all) {
    const int m = static_cast<int>(SoloffTerms(orders).size());
    Eigen::VectorXd cx(m), cy(m);
    for (int t = 0; t < m; ++t) {
      cx[t] = 100.0 * std::sin(1.0 + t);
      cy[t] = 80.0 * std::cos(2.0 + t);
    }
    const SoloffModel model(orders, {0.01, -0.02, 0.005}, {0.05, 0.04, 0.02}, cx, cy);
    std::vector<double> row(m);
    for (int s = 0; s < 25; ++s) {
      const Eigen::Vector3d w(0.01 + 0.04 * std::sin(s), -0.02 + 0.03 * std::cos(3.0 * s),
                              0.005 + 0.02 * std::sin(7.0 * s));
      model.DesignRow(w, row.data());
      const Eigen::Map<const Eigen::VectorXd> r(row.data(), m);
      const Eigen::Vector2d expected(r.dot(cx), r.dot(cy));
      EXPECT_LE((model.Project(w) - expected).norm(), 1e-9 * (1 + expected.norm()))
          << orders.ToString();
      Eigen::Matrix<double, 2, 3> jacobian;
      EXPECT_LE((model.ProjectWithJacobian(w, &jacobian) - expected).norm(),
                1e-9 * (1 + expected.norm()))
          << orders.ToString();
      Eigen::Matrix<double, 2, 3> numeric;
      for (int axis = 0; axis < 3; ++axis) {
        const Eigen::Vector3d h = 1e-7 * Eigen::Vector3d::Unit(axis);
        numeric.col(axis) = (model.Project(w + h) - model.Project(w - h)) / 2e-7;
      }
      EXPECT_LE((jacobian - numeric).norm(), 1e-5 * numeric.norm()) << orders.ToString();
      EXPECT_LE((model.ProjectJacobian(w) - jacobian).norm(), 1e-12 * jacobian.norm());
    }
  }
}

// Issue 4: held-out points inside the volume reproject within 0.02 px RMS (noise-free).
TEST(SoloffFit, HeldOutReprojectionNoiseFree) {
  const auto rig = DistortedRig();
  const auto held_out = HeldOutPoints(rig, 500);
  for (const auto& camera : rig) {
    CalibrationSummary summary;
    const auto model = FitSoloff(PlatePoints(camera, 4), {1024, 1024}, {}, &summary);
    double sum_sq = 0;
    for (const auto& w : held_out) sum_sq += (model->Project(w) - camera.Project(w)).squaredNorm();
    const double rms_px = std::sqrt(sum_sq / held_out.size());
    EXPECT_LE(rms_px, 0.02) << camera.name << ": " << summary.BriefReport();
    RecordProperty(camera.name + "_held_out_rms_px", std::to_string(rms_px));
    std::printf("%s held-out RMS %.5f px; %s\n", camera.name.c_str(), rms_px,
                summary.BriefReport().c_str());
    EXPECT_EQ(summary.statistics.outlier_count, 0) << summary.BriefReport();
    EXPECT_EQ(summary.statistics.planes.size(), 4u);
    EXPECT_GT(summary.statistics.condition_number, 1);
    EXPECT_LT(summary.statistics.condition_number, 1e3);
  }
}

// The pinhole fit (DLT start, Ceres refinement) recovers the true distorted camera.
TEST(PinholeFit, RecoversTheTrueCameraFromFourPlates) {
  const auto rig = DistortedRig();
  const auto held_out = HeldOutPoints(rig, 300);
  for (const auto& camera : rig) {
    CalibrationSummary summary;
    PinholeFitOptions options;
    const auto model = FitPinhole(PlatePoints(camera, 4), camera.image_size, options, &summary);
    double sum_sq = 0;
    for (const auto& w : held_out) sum_sq += (model->Project(w) - camera.Project(w)).squaredNorm();
    const double rms_px = std::sqrt(sum_sq / held_out.size());
    EXPECT_LE(rms_px, 0.001) << camera.name << ": " << summary.BriefReport();
    EXPECT_NEAR(model->parameters().fx, camera.fx, 1e-3 * camera.fx);
    EXPECT_NEAR(model->parameters().k1, camera.k1, 1e-3);
    // One plate height cannot fix a pinhole camera here: refused.
    EXPECT_THROW(FitPinhole(PlatePoints(camera, 1), camera.image_size, options), InputError)
        << "one plane";
  }
}

struct FittedRig {
  std::vector<std::unique_ptr<CameraModel>> models;
  std::vector<const CameraModel*> pointers;
};

FittedRig FitRig(const std::vector<synth::PinholeCamera>& rig, double noise_px) {
  FittedRig fitted;
  for (std::size_t i = 0; i < rig.size(); ++i) {
    fitted.models.push_back(
        FitSoloff(PlatePoints(rig[i], 4, noise_px, 11 + i), rig[i].image_size, {}));
    fitted.pointers.push_back(fitted.models.back().get());
  }
  return fitted;
}

// Issue 4: noise-free, triangulation within 1/20 of a pixel footprint.
TEST(Triangulate, WithinOneTwentiethOfAPixelFootprint) {
  const auto rig = DistortedRig();
  const FittedRig fitted = FitRig(rig, 0);
  double worst_ratio = 0, sum_sq_ratio = 0;
  const auto held_out = HeldOutPoints(rig, 300);
  for (const auto& w : held_out) {
    std::vector<Eigen::Vector2d> pixels;
    double footprint_m = 0;  // mean over the cameras of depth / focal length
    for (const auto& camera : rig) {
      pixels.push_back(camera.Project(w));
      footprint_m += camera.Depth(w) / camera.fx / rig.size();
    }
    const TriangulatedPoint p = Triangulate(fitted.pointers, pixels);
    ASSERT_TRUE(p.converged);
    EXPECT_TRUE(p.inside_volume);
    EXPECT_LE(p.rms_residual_px, 0.02);
    const double ratio = (p.world - w).norm() / footprint_m;
    worst_ratio = std::max(worst_ratio, ratio);
    sum_sq_ratio += ratio * ratio;
  }
  const double rms_ratio = std::sqrt(sum_sq_ratio / held_out.size());
  std::printf("3-D error in pixel footprints: RMS %.4f, max %.4f\n", rms_ratio, worst_ratio);
  EXPECT_LE(rms_ratio, 1.0 / 20) << "RMS 3-D error in pixel footprints";
}

// Issue 4: with 0.05 px dot noise, 3-D error within twice the noise propagated through the
// geometry (the covariance for 1 px noise scaled by 0.05^2).
TEST(Triangulate, NoisyErrorWithinTwiceThePropagatedNoise) {
  const double sigma_px = 0.05;
  const auto rig = DistortedRig();
  const FittedRig fitted = FitRig(rig, sigma_px);
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0, sigma_px);
  double sum_sq_error = 0, sum_propagated = 0;
  const auto held_out = HeldOutPoints(rig, 500);
  for (const auto& w : held_out) {
    std::vector<Eigen::Vector2d> pixels;
    for (const auto& camera : rig) {
      pixels.push_back(camera.Project(w) + Eigen::Vector2d(noise(rng), noise(rng)));
    }
    const TriangulatedPoint p = Triangulate(fitted.pointers, pixels);
    ASSERT_TRUE(p.converged);
    sum_sq_error += (p.world - w).squaredNorm();
    sum_propagated += sigma_px * sigma_px * p.covariance.trace();
  }
  const double rms_error = std::sqrt(sum_sq_error / held_out.size());
  const double rms_propagated = std::sqrt(sum_propagated / held_out.size());
  EXPECT_LE(rms_error, 2 * rms_propagated)
      << "rms 3-D error " << rms_error << " m, propagated " << rms_propagated << " m";
}

TEST(Triangulate, PointsOutsideTheVolumeAreFlagged) {
  const auto rig = DistortedRig();
  const FittedRig fitted = FitRig(rig, 0);
  const Eigen::Vector3d outside(0.0, 0.0, 0.03);  // 15 mm above the top plate
  std::vector<Eigen::Vector2d> pixels;
  for (const auto& camera : rig) pixels.push_back(camera.Project(outside));
  const TriangulatedPoint p = Triangulate(fitted.pointers, pixels);
  EXPECT_FALSE(p.inside_volume);
  EXPECT_TRUE(p.world.allFinite());
}

TEST(LineOfSight, ExactPointsProjectOntoThePixelAndLieNearAStraightLine) {
  const auto rig = DistortedRig();
  const auto model = FitSoloff(PlatePoints(rig[1], 4), {1024, 1024}, {});
  for (const auto& w : HeldOutPoints(rig, 20)) {
    const Eigen::Vector2d pixel = rig[1].Project(w);
    const LineOfSight line = ComputeLineOfSight(*model, pixel);
    ASSERT_TRUE(line.converged);
    ASSERT_EQ(line.samples.size(), 7u);
    for (const auto& s : line.samples) EXPECT_LE((model->Project(s) - pixel).norm(), 1e-8);
    EXPECT_NEAR(line.direction.norm(), 1, 1e-12);
    EXPECT_TRUE(model->volume().Contains(line.point, 1e-6));
    // The true ray is straight; the fitted model's is nearly so (under 1/20 of the 125 um
    // pixel footprint).
    EXPECT_LE(line.max_deviation_m, 6e-6);
    // The true point is on the line of sight within a small fraction of a pixel footprint.
    const Eigen::Vector3d d = w - line.point;
    EXPECT_LE((d - d.dot(line.direction) * line.direction).norm(), 1e-5);
  }
}

TEST(CameraFile, SoloffAndPinholeRoundTrip) {
  const auto rig = DistortedRig();
  auto soloff = FitSoloff(PlatePoints(rig[2], 4), {1024, 1024}, {});
  soloff->set_name("cam3");
  PinholeModel pinhole(testing::ToParameters(rig[0]));
  pinhole.set_name("truth");
  pinhole.set_image_size({1024, 1024});
  pinhole.set_volume(soloff->volume());
  for (const CameraModel* model :
       {static_cast<const CameraModel*>(soloff.get()), static_cast<const CameraModel*>(&pinhole)}) {
    const std::string path = TempPath(model->name() + ".yaml");
    SaveCameraModel(*model, path);
    const auto loaded = LoadCameraModel(path);
    EXPECT_EQ(loaded->Kind(), model->Kind());
    EXPECT_EQ(loaded->name(), model->name());
    EXPECT_EQ(loaded->image_size(), model->image_size());
    EXPECT_EQ(loaded->volume().min, model->volume().min);
    EXPECT_EQ(loaded->statistics().planes.size(), model->statistics().planes.size());
    for (const auto& w : HeldOutPoints(rig, 10)) {
      EXPECT_LE((loaded->Project(w) - model->Project(w)).norm(), 1e-9);
    }
  }
}

TEST(CameraFile, BadFilesNameTheKey) {
  const std::string path = TempPath("bad.yaml");
  std::ofstream(path) << "kind: soloff\nimage_size: [10, 10]\nsoloff:\n  orders: [3, 3, 2]\n"
                         "  world_centre: [0, 0, 0]\n  world_scale: [1, 1, 1]\n"
                         "  coefficients_x: [1, 2]\n  coefficients_y: [1, 2]\n";
  try {
    LoadCameraModel(path);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("coefficients_x"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("bad.yaml"), std::string::npos) << e.what();
  }
  // Issue 31, item 12: a mirrored rotation and an absurd distortion are refused by key.
  const std::string pinhole =
      "kind: pinhole\nimage_size: [10, 10]\nvolume: {min: [0, 0, 0], max: [1, 1, 1]}\npinhole:\n  "
      "fx: 100\n  fy: 100\n  cx: 5\n  cy: 5\n"
      "  translation_camera_from_world: [0, 0, 1]\n";
  auto message = [&](const std::string& extra) -> std::string {
    std::ofstream(path) << pinhole << extra;
    try {
      LoadCameraModel(path);
    } catch (const InputError& e) {
      return e.what();
    }
    return "";
  };
  EXPECT_EQ(message("  rotation_camera_from_world: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n"), "");
  EXPECT_NE(
      message("  rotation_camera_from_world: [1, 0, 0, 0, 1, 0, 0, 0, -1]\n").find("reflection"),
      std::string::npos);
  EXPECT_NE(message("  rotation_camera_from_world: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n  k1: 1e300\n")
                .find("pinhole.k1"),
            std::string::npos);
  std::ofstream(path) << "kind: fisheye\nimage_size: [10, 10]\n";
  EXPECT_THROW(LoadCameraModel(path), InputError);
  EXPECT_THROW(LoadCameraModel(TempPath("missing.yaml")), InputError);
}

}  // namespace
}  // namespace chutelab::calibration
