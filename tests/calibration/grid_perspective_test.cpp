// Grid matching under strong perspective: a camera looking along +Y, tilted, so the plate
// rows are foreshortened (the far rows much closer together than the near ones).
#include <gtest/gtest.h>

#include <cstdio>

#include <opencv2/core.hpp>

#include "chutelab/calibration/dots.h"
#include "chutelab/calibration/grid.h"
#include "chutelab/core/error.h"
#include "chutelab/synth/dot_plate.h"

namespace chutelab::calibration {
namespace {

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

// Counts matches whose dot is not the rendered dot at the matched (row, col).
int WrongMatches(const synth::DotPlateImage& rendered, const std::vector<Dot>& dots,
                 const std::vector<GridMatch>& matches, bool print) {
  int wrong = 0;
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
    if (!nearest || best > 1 || nearest->row != m.row || nearest->col != m.col) {
      ++wrong;
      if (print && nearest) {
        std::printf("  matched (%d, %d), truth (%d, %d) at (%.1f, %.1f)\n", m.row, m.col,
                    nearest->row, nearest->col, nearest->image.x(), nearest->image.y());
      }
    }
  }
  return wrong;
}

// The oblique camera of the bundled PTV rig (data_samples/rigs/ptv_rig.yaml, cam1): looking
// along +Y from below the plate's -Y edge, tilted ~23 degrees, barrel distortion.
synth::PinholeCamera ObliqueCamera() {
  auto camera = synth::PinholeCamera::LookAt({0.0, -0.10, 0.24}, {0.0, 0.0, 0.015}, {0, 1, 0}, 2200,
                                             {512, 512});
  camera.k1 = -0.04;
  return camera;
}

TEST(GridMatchingPerspective, ForeshortenedRowsAtEveryPlateHeight) {
  const synth::DotPlateGeometry geometry;
  const PlateDescription plate = Describe(geometry);
  synth::DotPlateRender render;
  render.noise = 0.01;
  for (double z : {0.0, 0.01, 0.02, 0.03}) {
    const auto rendered = synth::RenderDotPlate(ObliqueCamera(), geometry, z, render);
    const auto dots = DetectDots(rendered.image, {});
    int visible = 0;
    for (const auto& t : rendered.dots) visible += t.visible;
    GridMatchSummary summary;
    const auto matches = MatchPlateGrid(dots, plate, {}, &summary);
    const int wrong = WrongMatches(rendered, dots, matches, true);
    std::printf(
        "Z = %.2f m: %zu dots detected, %zu matched, %d wrong, %d visible, orientation by "
        "convention: %d\n",
        z, dots.size(), matches.size(), wrong, visible, summary.orientation_by_convention);
    // The symmetric marker pair and the plate's edges out of view: two orientations fit.
    EXPECT_TRUE(summary.orientation_by_convention) << "Z = " << z;
    EXPECT_EQ(wrong, 0) << "Z = " << z;
    EXPECT_GE(static_cast<int>(matches.size()), visible - 2) << "Z = " << z;
  }
}

// The whole plate in view, the camera turned so the plate's columns run along image -x: the
// convention would pick the wrong orientation, but that one runs off the plate (the two
// markers are not central), so the lattice that matches more dots must win.
TEST(GridMatchingPerspective, PlateEdgeDecidesAgainstTheConvention) {
  const synth::DotPlateGeometry geometry;
  auto camera = synth::PinholeCamera::LookAt({0.01, -0.12, 0.45}, {0.0, 0.0, 0.0}, {0, -1, 0}, 1500,
                                             {512, 512});
  const auto rendered = synth::RenderDotPlate(camera, geometry, 0.0, {});
  const auto dots = DetectDots(rendered.image, {});
  int visible = 0;
  for (const auto& t : rendered.dots) visible += t.visible;
  GridMatchSummary summary;
  const auto matches = MatchPlateGrid(dots, Describe(geometry), {}, &summary);
  const int wrong = WrongMatches(rendered, dots, matches, true);
  std::printf("%zu dots detected, %zu matched, %d wrong, %d visible\n", dots.size(), matches.size(),
              wrong, visible);
  EXPECT_EQ(visible, geometry.rows * geometry.cols);
  EXPECT_EQ(wrong, 0);
  EXPECT_EQ(static_cast<int>(matches.size()), visible);
  EXPECT_FALSE(summary.orientation_by_convention);
}

// Issue 31, row 11: a plate image flipped top to bottom (a camera's flip setting, a mirror in
// the light path). Two markers, or any marker set with a mirror axis, match it as well as the
// true image, and the camera comes out mirrored in Y with the same residuals (the PTV run warns
// of that camera). Three markers with no mirror axis match only the true image: the flipped one
// is refused, naming the mirror.
TEST(GridMatchingPerspective, AMirroredImageOfAChiralMarkerSetIsRefused) {
  synth::DotPlateGeometry geometry;
  geometry.markers = {{10, 10, 0.0024}, {10, 12, 0.0024}, {13, 10, 0.0024}};  // sides 2, 3, 3.6
  const auto rendered = synth::RenderDotPlate(ObliqueCamera(), geometry, 0.01, {});
  const auto dots = DetectDots(rendered.image, {});
  GridMatchSummary summary;
  const auto matches = MatchPlateGrid(dots, Describe(geometry), {}, &summary);
  EXPECT_EQ(WrongMatches(rendered, dots, matches, true), 0);
  EXPECT_FALSE(summary.orientation_by_convention);
  cv::Mat flipped;
  cv::flip(rendered.image, flipped, 0);
  try {
    MatchPlateGrid(DetectDots(flipped, {}), Describe(geometry), {}, nullptr);
    FAIL() << "the mirrored image was matched";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("mirrored"), std::string::npos) << e.what();
  }
  // The bundled plate's two markers: the flipped image matches every dot, with rows reversed.
  const synth::DotPlateGeometry two;
  const cv::Mat image = synth::RenderDotPlate(ObliqueCamera(), two, 0.01, {}).image;
  cv::flip(image, flipped, 0);
  EXPECT_EQ(MatchPlateGrid(DetectDots(flipped, {}), Describe(two), {}, nullptr).size(),
            MatchPlateGrid(DetectDots(image, {}), Describe(two), {}, nullptr).size());
}

}  // namespace
}  // namespace chutelab::calibration
