// Issue 15: calibration from real target photographs. The MyPTV example rig (three cameras, a
// three-level target of 437 dots, ../shared/ptv_ref/myptv_example) from its images with only
// the unit given, checked against MyPTV's own dot lists; units and polarity checked; plates that
// disagree refused; a camera fitted from points alone claims no image size.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "chutelab/calibration/pipeline.h"
#include "chutelab/calibration/target.h"
#include "chutelab/core/error.h"
#include "chutelab/core/image.h"
#include "chutelab/core/text_table.h"
#include "require.h"
#include "test_util.h"

namespace chutelab::calibration {
namespace {

namespace fs = std::filesystem;

std::string MyptvDir() { return std::string(CHUTELAB_SHARED_DIR) + "/ptv_ref/myptv_example"; }

#define REQUIRE_MYPTV() CHUTELAB_REQUIRE(fs::exists(MyptvDir()), MyptvDir())

PipelineInput TargetInput(int cam) {
  PipelineInput input;
  input.target_path = MyptvDir() + "/target_file";
  input.target_image = MyptvDir() + "/cal" + std::to_string(cam) + ".tif";
  input.start_path = MyptvDir() + "/cam" + std::to_string(cam) + "_manualPoints";
  return input;
}

std::string RefusalOf(const PipelineInput& input, const PipelineOptions& options) {
  try {
    RunCalibration(input, options);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

// The whole chain from calN.tif, target_file and the manual points with only the unit given:
// >= 98 % of MyPTV's dots (camN_cal_points) found and matched to the same target dot (the same
// image blob: within 5 px of MyPTV's centre, about one diameter of these 4.3-5.2 px dots; the
// nearest other dot is ~30 px away), on all three cameras; the reprojection RMS of the selected
// model over all of those dots (our centres, none left out) <= 0.22, 0.45, 0.45 px. How many
// centres lie within 1 px of MyPTV's is printed (the others are mostly MyPTV's glint-pulled
// centres, 1.3-2.7 px off the model where ours are 0.2-0.9 px off).
TEST(MyptvTarget, WholeChainFindsMyptvsDots) {
  REQUIRE_MYPTV();
  const double rms_bounds[3] = {0.22, 0.45, 0.45};
  for (int cam = 1; cam <= 3; ++cam) {
    PipelineOptions options;
    options.world_unit = WorldUnit::kMillimetre;
    const PipelineResult result = RunCalibration(TargetInput(cam), options);
    const auto reference = ReadCalibrationPoints(
        MyptvDir() + "/cam" + std::to_string(cam) + "_cal_points", WorldUnit::kMillimetre);
    // Same target dot, and within 1 px of MyPTV's centre; within 5 px (the same blob, the centre
    // estimates differ: a glint, MyPTV's heavy tail); farther: another dot.
    const double blob_px = 5.0;
    int same = 0, near = 0, elsewhere = 0, all_count = 0;
    double sum_sq = 0, all_sq = 0;  // all_sq: our model at our centres of MyPTV's dots
    for (const auto& r : reference) {
      for (const auto& p : result.points) {
        if ((p.world - r.world).norm() > 1e-9) continue;
        const double d = (p.pixel - r.pixel).norm();
        if (d <= 1.0) {
          ++same;
          sum_sq += d * d;
        } else {
          if (d <= blob_px) {
            ++near;
          } else {
            ++elsewhere;
          }
          const Eigen::Vector2d model = result.calibration.model->Project(r.world);
          std::printf(
              "  %.2f px from MyPTV's %.2f %.2f; off the model: MyPTV's %.2f px, ours %.2f px\n", d,
              r.pixel.x(), r.pixel.y(), (r.pixel - model).norm(), (p.pixel - model).norm());
        }
        all_sq += (result.calibration.model->Project(p.world) - p.pixel).squaredNorm();
        ++all_count;
      }
    }
    const double fraction = double(same + near) / reference.size();
    std::printf(
        "cam%d: %s\n  %d of %zu MyPTV dots matched to the same target dot and within 1 px (RMS "
        "distance %.3f px), %d more in the same blob (1-%g px): %.1f %%; %d elsewhere; %zu points "
        "fitted; %s; reprojection RMS over all of MyPTV's dots (our centres, none rejected) "
        "%.4f px\n",
        cam, result.log.back().c_str(), same, reference.size(),
        std::sqrt(sum_sq / std::max(1, same)), near, blob_px, 100 * fraction, elsewhere,
        result.points.size(), result.calibration.summary.BriefReport().c_str(),
        std::sqrt(all_sq / all_count));
    EXPECT_GE(fraction, 0.98) << "cam" << cam << ": measured " << same + near << " of "
                              << reference.size();
    EXPECT_EQ(elsewhere, 0) << "cam" << cam;
    const double rms_all = std::sqrt(all_sq / all_count);
    EXPECT_LE(rms_all, rms_bounds[cam - 1]) << "cam" << cam << ": measured " << rms_all;
    EXPECT_LE(result.calibration.summary.statistics.rms_px, 0.5) << "cam" << cam;
  }
}

// Polarity found from the start points (the MyPTV dots are bright); a wrong setting stops with
// the setting to change.
TEST(MyptvTarget, PolarityFoundOrChecked) {
  REQUIRE_MYPTV();
  const cv::Mat image = ReadImage(MyptvDir() + "/cal1.tif");
  EXPECT_EQ(DetectPolarity(image), DotPolarity::kBright);
  PipelineOptions options;
  options.world_unit = WorldUnit::kMillimetre;
  options.detection.polarity = DotPolarity::kDark;
  const std::string refusal = RefusalOf(TargetInput(1), options);
  EXPECT_NE(refusal.find("calibration.detection.polarity=bright"), std::string::npos) << refusal;
}

// The target file in mm read as metres: dots 3 m apart. Stop, naming the setting.
TEST(MyptvTarget, UnitCheckedAgainstTheTarget) {
  REQUIRE_MYPTV();
  const std::string refusal = RefusalOf(TargetInput(2), PipelineOptions{});
  EXPECT_NE(refusal.find("calibration.world_unit=mm"), std::string::npos) << refusal;
  EXPECT_NE(refusal.find("target_file"), std::string::npos) << refusal;
  PipelineInput points;
  points.points_path = MyptvDir() + "/cam2_cal_points";
  const std::string points_refusal = RefusalOf(points, PipelineOptions{});
  EXPECT_NE(points_refusal.find("calibration.world_unit=mm"), std::string::npos) << points_refusal;
}

// Every target dot not found keeps a rule, and the report lists them with the fit's rejections.
TEST(MyptvTarget, RejectedDotsKeepTheirRuleInTheReport) {
  REQUIRE_MYPTV();
  PipelineOptions options;
  options.world_unit = WorldUnit::kMillimetre;
  options.calibrate.model = ModelChoice::kSoloff;
  const PipelineResult result = RunCalibration(TargetInput(3), options);
  EXPECT_EQ(result.points.size() + result.target_rejected.size(), 437u);
  for (const auto& r : result.target_rejected) EXPECT_FALSE(r.rule.empty());
  const fs::path dir = fs::temp_directory_path() / "chutelab_cal15_report";
  fs::create_directories(dir);
  const auto paths = WriteCalibrationReport(result.calibration, result.points,
                                            (dir / "cam3").string(), result.target_rejected);
  std::ifstream in(paths[0]);
  const std::string text((std::istreambuf_iterator<char>(in)), {});
  if (!result.target_rejected.empty()) {
    EXPECT_NE(text.find("## Target dots not found"), std::string::npos);
  }
  if (result.calibration.summary.statistics.outlier_count > 0) {
    EXPECT_NE(text.find("## Dots rejected by the fit"), std::string::npos);
    EXPECT_NE(text.find("Rule: residual >"), std::string::npos);
  }
}

// Plates photographed by three different cameras, given as one camera's: refused (exit 2),
// not a camera file with a 30 px held-out error.
TEST(HeldOutCheck, PlatesFromDifferentCamerasAreRefused) {
  const auto rig = testing::DistortedRig();
  std::vector<CalibrationPoint> mixed;
  for (int level = 0; level < 4; ++level) {
    const auto points = testing::PlatePoints(rig[level % 3], 4, 0.05, 5 + level);
    const double z = -testing::VolumeHalf().z() + 2 * testing::VolumeHalf().z() * level / 3;
    for (const auto& p : points) {
      if (std::abs(p.world.z() - z) < 1e-9) mixed.push_back(p);
    }
  }
  CalibrateOptions options;  // two candidates keep the test short
  options.candidates = {"soloff 2-2-1", "pinhole k1"};
  std::string refusal;
  try {
    Calibrate(mixed, {1024, 1024}, options);
  } catch (const InputError& e) {
    refusal = e.what();
  }
  EXPECT_NE(refusal.find("disagree"), std::string::npos) << refusal;
  // A forced model is held to the same check.
  CalibrateOptions forced;
  forced.model = ModelChoice::kPinhole;
  refusal.clear();
  try {
    Calibrate(mixed, {1024, 1024}, forced);
  } catch (const InputError& e) {
    refusal = e.what();
  }
  EXPECT_NE(refusal.find("disagree"), std::string::npos) << refusal;
  // The same plates from one camera pass.
  EXPECT_NO_THROW(Calibrate(testing::PlatePoints(rig[0], 4, 0.05), {1024, 1024}, options));
  const CalibrationResult one =
      Calibrate(testing::PlatePoints(rig[0], 4, 0.05), {1024, 1024}, forced);
  EXPECT_GE(one.selection[0].held_out_rms_px, 0) << one.selection_reason;
  EXPECT_NE(one.selection_reason.find("forced"), std::string::npos) << one.selection_reason;
}

// Issue 15 bound: 0.05 px centre noise on four plates of a distorted pinhole rig; the selected
// model within 0.01 px of the truth inside the volume, triangulation within 1/20 px footprint.
TEST(NoisyPlates, HeldOutModelErrorAndTriangulation) {
  const auto rig = testing::DistortedRig();
  std::vector<std::unique_ptr<CameraModel>> models;
  std::vector<const CameraModel*> pointers;
  const auto held_out = testing::HeldOutPoints(rig, 400);
  for (std::size_t c = 0; c < rig.size(); ++c) {
    CalibrationResult result =
        Calibrate(testing::PlatePoints(rig[c], 4, 0.05, 21 + c), {1024, 1024}, {});
    double sum_sq = 0;
    for (const auto& w : held_out) {
      sum_sq += (result.model->Project(w) - rig[c].Project(w)).squaredNorm();
    }
    const double rms = std::sqrt(sum_sq / held_out.size());
    std::printf("%s: %s; model error %.5f px\n", rig[c].name.c_str(),
                result.selection_reason.c_str(), rms);
    EXPECT_LE(rms, 0.01) << rig[c].name << ": measured " << rms;
    models.push_back(std::move(result.model));
    pointers.push_back(models.back().get());
  }
  double sum_sq_ratio = 0;
  for (const auto& w : held_out) {
    std::vector<Eigen::Vector2d> pixels;
    double footprint_m = 0;
    for (const auto& camera : rig) {
      pixels.push_back(camera.Project(w));
      footprint_m += camera.Depth(w) / camera.fx / rig.size();
    }
    const TriangulatedPoint p = Triangulate(pointers, pixels);
    ASSERT_TRUE(p.converged);
    const double ratio = (p.world - w).norm() / footprint_m;
    sum_sq_ratio += ratio * ratio;
  }
  const double rms_ratio = std::sqrt(sum_sq_ratio / held_out.size());
  std::printf("triangulation RMS error %.4f px footprints\n", rms_ratio);
  EXPECT_LE(rms_ratio, 1.0 / 20) << "measured " << rms_ratio;
}

// A camera fitted from points alone claims no image size; its file loads.
TEST(PointsCamera, NoImageSizeIsClaimed) {
  const auto rig = testing::DistortedRig();
  const fs::path dir = fs::temp_directory_path() / "chutelab_cal15_points";
  fs::create_directories(dir);
  const std::string path = (dir / "points.txt").string();
  {
    std::ofstream out(path);
    for (const auto& p : testing::PlatePoints(rig[0], 4)) {
      out << p.pixel.x() << " " << p.pixel.y() << " " << p.world.x() << " " << p.world.y() << " "
          << p.world.z() << "\n";
    }
  }
  PipelineInput input;
  input.points_path = path;
  PipelineOptions options;
  options.calibrate.model = ModelChoice::kSoloff;
  const PipelineResult result = RunCalibration(input, options);
  EXPECT_EQ(result.calibration.model->image_size(), cv::Size(0, 0));
  SaveCameraModel(*result.calibration.model, (dir / "cam.yaml").string());
  const auto loaded = LoadCameraModel((dir / "cam.yaml").string());
  EXPECT_EQ(loaded->image_size(), cv::Size(0, 0));
  options.image_size = {1024, 1024};
  EXPECT_EQ(RunCalibration(input, options).calibration.model->image_size(), cv::Size(1024, 1024));
}

}  // namespace
}  // namespace chutelab::calibration
