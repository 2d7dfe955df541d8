// The whole calibration: synthetic plate images at four heights -> camera model, model
// selection, the report; ill-conditioned inputs (the MyPTV chain: target_test.cpp).
#include "chutelab/calibration/pipeline.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "chutelab/core/error.h"
#include "chutelab/core/image.h"
#include "chutelab/synth/dot_plate.h"
#include "test_util.h"

namespace chutelab::calibration {
namespace {

namespace fs = std::filesystem;

std::string TempDir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("chutelab_cal_" + name);
  fs::create_directories(dir);
  return dir.string();
}

double HeldOutRms(const CameraModel& model, const synth::PinholeCamera& truth) {
  const auto held_out = testing::HeldOutPoints({truth}, 400);
  double sum_sq = 0;
  for (const auto& w : held_out) sum_sq += (model.Project(w) - truth.Project(w)).squaredNorm();
  return std::sqrt(sum_sq / held_out.size());
}

// Renders the plate at four heights for `camera` and writes the plate file.
PipelineInput WritePlateSet(const synth::PinholeCamera& camera, const std::string& dir,
                            const synth::DotPlateRender& render) {
  const synth::DotPlateGeometry geometry;
  PipelineInput input;
  input.plate_path = dir + "/plate.yaml";
  std::ofstream(input.plate_path)
      << "rows: 21\ncols: 21\npitch_m: 0.005\ndot_diameter_m: 0.0012\npolarity: dark\n"
         "reference: {row: 0, col: 0, X: -0.05, Y: -0.05}\n"
         "markers:\n  - {row: 10, col: 10, diameter_m: 0.0024}\n"
         "  - {row: 10, col: 12, diameter_m: 0.0024}\n";
  for (int level = 0; level < 4; ++level) {
    const double z = -0.015 + 0.01 * level;
    const auto rendered = synth::RenderDotPlate(camera, geometry, z, render);
    const std::string path = dir + "/plate_" + std::to_string(level) + ".png";
    WriteImage(path, rendered.image);
    input.plate_images.push_back({z, path, {}});
  }
  return input;
}

TEST(Pipeline, PlateImagesAtFourHeightsSelectAModelAndWriteTheReport) {
  const auto camera = testing::DistortedRig()[1];
  const std::string dir = TempDir("plates");
  const PipelineInput input = WritePlateSet(camera, dir, {});
  PipelineOptions options;
  const PipelineResult result = RunCalibration(input, options);
  for (const auto& line : result.log) std::printf("%s\n", line.c_str());
  std::printf("%s\n%s\n", result.calibration.summary.BriefReport().c_str(),
              result.calibration.selection_reason.c_str());
  EXPECT_GE(result.points.size(), 4u * 441u * 95 / 100);
  EXPECT_NE(result.calibration.validation_scheme.find("leave-one-plane-out (4 planes)"),
            std::string::npos);
  EXPECT_EQ(result.calibration.selection.size(), options.calibrate.candidates.size());
  EXPECT_FALSE(result.calibration.selection_reason.empty());
  const double rms = HeldOutRms(*result.calibration.model, camera);
  std::printf("held-out RMS vs truth %.4f px (model %s)\n", rms,
              result.calibration.model->Kind().c_str());
  // Dot centres carry ~0.01 px of detection error; the fitted model must stay near that.
  EXPECT_LE(rms, 0.02);
  const auto files = WriteCalibrationReport(result.calibration, result.points, dir + "/cam2");
  for (const auto& f : files) EXPECT_GT(fs::file_size(f), 100u) << f;
  const cv::Mat png = cv::imread(files[1]);
  EXPECT_EQ(png.cols, camera.image_size.width);
}

// --- ill-conditioned inputs: an accurate fit or a clear refusal ---------------------------

std::vector<CalibrationPoint> Points(const synth::PinholeCamera& camera,
                                     const std::vector<double>& levels, double x0, double x1,
                                     double y0, double y1, double pitch,
                                     const Eigen::Vector3d& offset = Eigen::Vector3d::Zero(),
                                     double scale = 1.0) {
  std::vector<CalibrationPoint> points;
  for (double z : levels) {
    for (double x = x0; x <= x1 + 1e-12; x += pitch) {
      for (double y = y0; y <= y1 + 1e-12; y += pitch) {
        const Eigen::Vector3d w(x, y, z);
        if (!camera.Sees(w, 5)) continue;
        points.push_back({camera.Project(w), scale * (w + offset)});
      }
    }
  }
  return points;
}

std::string RefusalOf(std::span<const CalibrationPoint> points, const CalibrateOptions& options) {
  try {
    Calibrate(points, {1024, 1024}, options);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(IllConditioned, TooFewPlanesDotsOrALine) {
  const auto camera = testing::DistortedRig()[0];
  CalibrateOptions soloff;
  soloff.model = ModelChoice::kSoloff;
  // Two plate heights cannot fix a quadratic in Z.
  EXPECT_NE(RefusalOf(Points(camera, {0, 0.01}, -0.05, 0.05, -0.05, 0.05, 0.005), soloff)
                .find("too few plate heights"),
            std::string::npos);
  // 19 terms, 12 dots.
  EXPECT_NE(RefusalOf(Points(camera, {-0.01, 0, 0.01}, 0, 0.005, 0, 0.005, 0.005), soloff)
                .find("too few dots"),
            std::string::npos);
  // One line of dots on every plate.
  EXPECT_NE(
      RefusalOf(Points(camera, {-0.01, 0, 0.01}, -0.05, 0.05, 0, 0, 0.002), soloff).find("line"),
      std::string::npos);
  // auto: every candidate refused -> one message listing why.
  CalibrateOptions automatic;
  EXPECT_NE(RefusalOf(Points(camera, {0}, -0.05, 0.05, 0, 0, 0.002), automatic)
                .find("no candidate model can be fitted"),
            std::string::npos);
}

// Plates 1 mm apart: the fit is accurate inside its thin volume, and the volume says how thin
// it is (so triangulation flags anything beyond it).
// One image given for two heights fits a degenerate model with a fine RMS: refused, both named.
TEST(IllConditioned, TheSameImageAtTwoHeights) {
  const auto camera = testing::DistortedRig()[1];
  const std::string dir = TempDir("same_image");
  PipelineInput input = WritePlateSet(camera, dir, {});
  input.plate_images[2].path = input.plate_images[1].path;
  try {
    RunCalibration(input, PipelineOptions{});
    ADD_FAILURE() << "the same image at two heights was calibrated";
  } catch (const InputError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("same pixels"), std::string::npos) << what;
    EXPECT_NE(what.find(input.plate_images[1].path), std::string::npos) << what;
  }
}

TEST(IllConditioned, PlatesOneMillimetreApart) {
  const auto camera = testing::DistortedRig()[0];
  const auto points = Points(camera, {0, 0.001, 0.002, 0.003}, -0.05, 0.05, -0.05, 0.05, 0.005);
  CalibrateOptions options;
  options.model = ModelChoice::kSoloff;
  std::string refusal;
  try {
    const CalibrationResult r = Calibrate(points, {1024, 1024}, options);
    EXPECT_NEAR(r.model->volume().Extent().z(), 0.003, 1e-12);
    double sum_sq = 0;
    int n = 0;
    for (double z : {0.0005, 0.0015, 0.0025}) {
      for (const auto& p : Points(camera, {z}, -0.045, 0.045, -0.045, 0.045, 0.0075)) {
        sum_sq += (r.model->Project(p.world) - p.pixel).squaredNorm();
        ++n;
      }
    }
    const double rms = std::sqrt(sum_sq / n);
    std::printf("plates 1 mm apart: between-plane RMS %.4f px, condition %.3g\n", rms,
                r.summary.statistics.condition_number);
    EXPECT_LE(rms, 0.02);
  } catch (const InputError& e) {
    refusal = e.what();
    EXPECT_NE(refusal.find("condition number"), std::string::npos) << refusal;
  }
}

// Dots only in one corner of the image: accurate inside that corner's volume; the volume
// (and so inside_volume) covers only the corner.
TEST(IllConditioned, DotsOnlyInOneCorner) {
  const auto camera = testing::DistortedRig()[0];
  const auto points =
      Points(camera, {-0.015, -0.005, 0.005, 0.015}, 0.03, 0.05, 0.03, 0.05, 0.0025);
  CalibrateOptions options;
  const CalibrationResult r = Calibrate(points, {1024, 1024}, options);
  const auto inside = Points(camera, {-0.01, 0.0, 0.01}, 0.032, 0.048, 0.032, 0.048, 0.004);
  double sum_sq = 0;
  for (const auto& p : inside) sum_sq += (r.model->Project(p.world) - p.pixel).squaredNorm();
  const double rms = std::sqrt(sum_sq / inside.size());
  std::printf("one corner: %s; inside RMS %.4f px\n", r.selection_reason.c_str(), rms);
  EXPECT_LE(rms, 0.02);
  EXPECT_FALSE(r.model->volume().Contains({0, 0, 0}));
}

// Heavy distortion (about 40 px at the corners): the selection must prefer a model that
// follows it.
TEST(IllConditioned, HeavyDistortion) {
  auto camera = testing::DistortedRig()[2];
  camera.k1 = -0.8;
  camera.k2 = 0.6;
  const auto points =
      Points(camera, {-0.015, -0.005, 0.005, 0.015}, -0.05, 0.05, -0.05, 0.05, 0.005);
  const CalibrationResult r = Calibrate(points, {1024, 1024}, CalibrateOptions{});
  const double rms = HeldOutRms(*r.model, camera);
  std::printf("heavy distortion: %s; held-out RMS %.4f px\n", r.selection_reason.c_str(), rms);
  EXPECT_LE(rms, 0.05);
}

// Raw millimetre coordinates far from the origin (X ~ 1000 mm, as if mm were read as m): the
// normalisation keeps the fit as accurate as with centred metres.
TEST(IllConditioned, RawMillimetresFarFromTheOrigin) {
  const auto camera = testing::DistortedRig()[0];
  const Eigen::Vector3d offset(1.0, -2.0, 0.5);
  const auto points = Points(camera, {-0.015, -0.005, 0.005, 0.015}, -0.05, 0.05, -0.05, 0.05,
                             0.005, offset, 1000.0);
  for (ModelChoice kind : {ModelChoice::kSoloff, ModelChoice::kPinhole}) {
    CalibrateOptions options;
    options.model = kind;
    const CalibrationResult r = Calibrate(points, {1024, 1024}, options);
    const auto held_out = testing::HeldOutPoints({camera}, 200);
    double sum_sq = 0;
    for (const auto& w : held_out) {
      sum_sq += (r.model->Project(1000.0 * (w + offset)) - camera.Project(w)).squaredNorm();
    }
    const double rms = std::sqrt(sum_sq / held_out.size());
    std::printf("raw mm far away, %s: held-out RMS %.5f px, condition %.3g\n",
                r.summary.model.c_str(), rms, r.summary.statistics.condition_number);
    EXPECT_LE(rms, 0.02) << r.summary.model;
  }
}

}  // namespace
}  // namespace chutelab::calibration
