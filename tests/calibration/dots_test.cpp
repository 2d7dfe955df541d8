#include "chutelab/calibration/dots.h"

#include <gtest/gtest.h>

#include <cstdio>

#include "chutelab/calibration/grid.h"
#include "chutelab/core/error.h"
#include "chutelab/synth/dot_plate.h"
#include "test_util.h"

namespace chutelab::calibration {
namespace {

struct Accuracy {
  double rms_vs_projection = 0;  // vs the exact projection of each dot centre
  double rms_vs_centroid = 0;    // vs the area centroid of each imaged dot
  int matched = 0, visible = 0, spurious = 0, invisible_detected = 0;
};

Accuracy Measure(const synth::DotPlateImage& rendered, const std::vector<Dot>& dots) {
  Accuracy a;
  double ss_p = 0, ss_c = 0;
  for (const auto& t : rendered.dots) a.visible += t.visible;
  for (const auto& d : dots) {
    const synth::RenderedDot* nearest = nullptr;
    double best = 1e9;
    for (const auto& t : rendered.dots) {
      const double dist = (d.centre - t.centroid).norm();
      if (dist < best) {
        best = dist;
        nearest = &t;
      }
    }
    if (!nearest || best > 1.0) {
      ++a.spurious;
      continue;
    }
    if (!nearest->visible) {
      ++a.invisible_detected;
      continue;
    }
    ++a.matched;
    ss_p += (d.centre - nearest->image).squaredNorm();
    ss_c += (d.centre - nearest->centroid).squaredNorm();
  }
  a.rms_vs_projection = std::sqrt(ss_p / std::max(1, a.matched));
  a.rms_vs_centroid = std::sqrt(ss_c / std::max(1, a.matched));
  return a;
}

synth::PinholeCamera Camera() { return testing::DistortedRig()[0]; }

// Issue 4: noise-free RMS <= 0.02 px; 2 % noise and blur <= 0.05 px. Both estimators are
// measured; the bound applies to the default (Gaussian fit).
TEST(DotDetection, CentreAccuracyNoiseFreeAndNoisy) {
  const synth::DotPlateGeometry plate;
  struct Case {
    const char* name;
    double noise, blur, bound;
  };
  for (const Case& c :
       {Case{"noise-free", 0.0, 0.8, 0.02}, Case{"2% noise + blur", 0.02, 1.5, 0.05}}) {
    synth::DotPlateRender render;
    render.noise = c.noise;
    render.blur_sigma_px = c.blur;
    render.vignetting = 0.3;
    render.gradient = 0.2;
    const auto rendered = synth::RenderDotPlate(Camera(), plate, 0.0, render);
    for (DotCentre method : {DotCentre::kCentroid, DotCentre::kGaussian}) {
      DotDetectionOptions options;
      options.centre = method;
      const Accuracy a = Measure(rendered, DetectDots(rendered.image, options));
      std::printf(
          "%s, %s: RMS %.4f px vs projected centres, %.4f px vs imaged centroids (%d of "
          "%d dots)\n",
          c.name, std::string(EnumToString(kDotCentreNames, method)).c_str(), a.rms_vs_projection,
          a.rms_vs_centroid, a.matched, a.visible);
      EXPECT_EQ(a.matched, a.visible);
      EXPECT_EQ(a.spurious, 0);
      if (method == DotDetectionOptions{}.centre) {
        EXPECT_LE(a.rms_vs_projection, c.bound) << c.name;
      }
    }
  }
}

TEST(DotDetection, BrightDotsSixteenBit) {
  synth::DotPlateRender render;
  render.dark_dots = false;
  render.bit_depth = 16;
  render.vignetting = 0.4;
  const auto rendered = synth::RenderDotPlate(Camera(), {}, 0.01, render);
  DotDetectionOptions options;
  options.polarity = DotPolarity::kBright;
  const Accuracy a = Measure(rendered, DetectDots(rendered.image, options));
  EXPECT_EQ(a.matched, a.visible);
  EXPECT_EQ(a.spurious, 0);
  EXPECT_LE(a.rms_vs_projection, 0.02);
}

TEST(DotDetection, DropsDotsCutByTheBorderAndRejectsDustAndReflections) {
  // A camera closer to the plate so the grid runs off the image on every side.
  auto camera = Camera();
  camera.fx = camera.fy = 6000;
  synth::DotPlateRender render;
  render.dust_specks = 40;
  render.reflections = 6;
  render.noise = 0.01;
  const auto rendered = synth::RenderDotPlate(camera, {}, 0.0, render);
  int cut = 0;
  for (const auto& t : rendered.dots) cut += !t.visible && camera.Sees(t.world);
  ASSERT_GT(cut, 10) << "the test needs dots cut by the border";
  DotDetectionSummary summary;
  const auto dots = DetectDots(rendered.image, {}, &summary);
  const Accuracy a = Measure(rendered, dots);
  EXPECT_EQ(a.invisible_detected, 0) << "a dot cut by the border was kept";
  EXPECT_GT(summary.dropped_border, 0);
  EXPECT_GT(summary.dropped_shape + summary.dropped_size + summary.dropped_relative_size, 0);
  EXPECT_LE(a.spurious, 2) << "dust or reflections taken for dots";
  // Dust may hide or touch a few dots; nearly all must be found.
  EXPECT_GE(a.matched, a.visible * 0.95);
}

TEST(DotDetection, RefusesColourOrFloatImages) {
  EXPECT_THROW(DetectDots(cv::Mat(10, 10, CV_32F, cv::Scalar(0)), {}), InputError);
  EXPECT_THROW(DetectDots(cv::Mat(10, 10, CV_8UC3, cv::Scalar(0)), {}), InputError);
  EXPECT_TRUE(DetectDots(cv::Mat(64, 64, CV_8U, cv::Scalar(128)), {}).empty());
}

// Grid matching: every match is the right (row, col), nearly every visible dot is matched.
struct GridCheck {
  int matched = 0, wrong = 0, visible = 0;
};

GridCheck CheckGrid(const synth::DotPlateImage& rendered, const std::vector<Dot>& dots,
                    const std::vector<GridMatch>& matches) {
  GridCheck c;
  for (const auto& t : rendered.dots) c.visible += t.visible;
  for (const auto& m : matches) {
    const synth::RenderedDot* nearest = nullptr;
    double best = 1e9;
    for (const auto& t : rendered.dots) {
      const double d = (dots[m.dot].centre - t.centroid).norm();
      if (d < best) {
        best = d;
        nearest = &t;
      }
    }
    ++c.matched;
    if (!nearest || best > 1 || nearest->row != m.row || nearest->col != m.col) ++c.wrong;
  }
  return c;
}

PlateDescription Describe(const synth::DotPlateGeometry& g) {
  PlateDescription p;
  p.rows = g.rows;
  p.cols = g.cols;
  p.pitch_m = g.pitch_m;
  p.dot_diameter_m = g.dot_diameter_m;
  p.reference_world = g.origin;
  for (const auto& m : g.markers) p.markers.push_back({m.row, m.col, m.diameter_m});
  return p;
}

TEST(GridMatching, EveryCameraOfTheRigWithMissingAndSpuriousDots) {
  const synth::DotPlateGeometry geometry;
  const PlateDescription plate = Describe(geometry);
  for (const auto& camera : testing::DistortedRig()) {
    const auto rendered = synth::RenderDotPlate(camera, geometry, 0.015, {});
    auto dots = DetectDots(rendered.image, {});
    // Remove every 17th dot (but not markers) and add spurious blobs between dots.
    std::vector<Dot> edited;
    for (std::size_t i = 0; i < dots.size(); ++i) {
      if (i % 17 != 5 || dots[i].diameter_px > 13) edited.push_back(dots[i]);
    }
    for (int k = 0; k < 8; ++k) {
      Dot fake = edited[k * 7];
      fake.centre += Eigen::Vector2d(9.5, 7.0);  // between lattice nodes
      edited.push_back(fake);
    }
    GridMatchSummary summary;
    const auto matches = MatchPlateGrid(edited, plate, {}, &summary);
    const GridCheck c = CheckGrid(rendered, edited, matches);
    EXPECT_EQ(c.wrong, 0) << camera.name;
    EXPECT_GE(c.matched, static_cast<int>(dots.size() * 16 / 17) - 2) << camera.name;
    EXPECT_GE(summary.unmatched, 8) << camera.name;
  }
}

TEST(GridMatching, OneMarkerAndMissingMarkers) {
  synth::DotPlateGeometry geometry;
  geometry.markers = {{4, 6, 0.0024}};
  const auto rendered = synth::RenderDotPlate(Camera(), geometry, 0.0, {});
  const auto dots = DetectDots(rendered.image, {});
  const auto matches = MatchPlateGrid(dots, Describe(geometry), {});
  const GridCheck c = CheckGrid(rendered, dots, matches);
  EXPECT_EQ(c.wrong, 0);
  EXPECT_EQ(c.matched, c.visible);
  // The plate file says two markers, the image has one.
  synth::DotPlateGeometry two = geometry;
  two.markers.push_back({10, 12, 0.0024});
  EXPECT_THROW(MatchPlateGrid(dots, Describe(two), {}), InputError);
}

}  // namespace
}  // namespace chutelab::calibration
