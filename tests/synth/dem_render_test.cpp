// The pieces of `chutelab render dem`: the image-to-chute map of the PIV camera, PIV pairs made
// from one snapshot (bead images displaced by the DEM velocity * dt) and the visible-bead truth
// on the PIV grid.
#include "chutelab/synth/dem_render.h"

#include <gtest/gtest.h>

#include <cmath>

#include "plain_render_options.h"

namespace chutelab::synth {
namespace {

// The lab's PIV camera (data_samples/rigs/piv_rig.yaml), smaller image: 1 m above the chute,
// looking straight down, image x downstream.
PinholeCamera PivCamera(cv::Size size = {192, 96}) {
  return PinholeCamera::LookAt({0, 1.0, 0}, {0, 0.01, 0}, {1, 0, 0}, 2200, size);
}

// Intensity-weighted centroid of an 8-bit image.
Eigen::Vector2d Centroid(const cv::Mat& image) {
  double sum = 0, sx = 0, sy = 0;
  for (int row = 0; row < image.rows; ++row) {
    for (int col = 0; col < image.cols; ++col) {
      const double v = image.at<std::uint8_t>(row, col);
      sum += v;
      sx += v * col;
      sy += v * row;
    }
  }
  return {sx / sum, sy / sum};
}

TEST(ChuteFromImage, ExactForAStraightDownCamera) {
  const PinholeCamera camera = PivCamera();
  const double surface_y = 0.012;
  const ChuteFromImage map = FitChuteFromImage(camera, surface_y);
  EXPECT_LT(map.rms_m, 1e-9);
  EXPECT_NEAR(map.px_per_m, 2200 / (1.0 - surface_y), 1e-6);
  // Image x runs downstream (+z), image y towards -x.
  EXPECT_GT(map.z_row.x(), 0);
  EXPECT_LT(map.x_row.y(), 0);
  for (const Eigen::Vector3d& p :
       {Eigen::Vector3d(0.01, surface_y, -0.02), Eigen::Vector3d(-0.015, surface_y, 0.03)}) {
    const Eigen::Vector2d pixel = camera.Project(p);
    EXPECT_NEAR(map.z_row.dot(Eigen::Vector3d(pixel.x(), pixel.y(), 1)), p.z(), 1e-9);
    EXPECT_NEAR(map.x_row.dot(Eigen::Vector3d(pixel.x(), pixel.y(), 1)), p.x(), 1e-9);
  }
}

// A rendered bead's image centre is its projected centre, in both frames of a pair, and the
// truth displacement is the DEM velocity * dt through the camera.
TEST(RenderPivPair, BeadImagesSitAtTheirProjectedCentresAndMoveByVelocityTimesDt) {
  const PinholeCamera camera = PivCamera();
  const SceneRenderer renderer(camera, PlainRenderOptions());
  Sphere bead;
  bead.centre = {0.004, 0.012, -0.003};
  bead.velocity = {0.05, -0.02, 1.1};  // m/s; y motion changes the scale only slightly
  bead.id = 42;
  const double dt = 2e-3;
  const PivPair pair = RenderPivPair(renderer, std::span<const Sphere>(&bead, 1), dt, 5);
  ASSERT_EQ(pair.visible.size(), 1u);
  const PivPairParticle& seen = pair.visible[0];
  EXPECT_EQ(seen.id, 42);
  EXPECT_GT(seen.visible_pixels, 20);
  const Eigen::Vector2d a = Centroid(pair.a), b = Centroid(pair.b);
  EXPECT_NEAR(a.x(), seen.pixel_a.x(), 0.05);
  EXPECT_NEAR(a.y(), seen.pixel_a.y(), 0.05);
  EXPECT_NEAR(b.x(), seen.pixel_b.x(), 0.05);
  EXPECT_NEAR(b.y(), seen.pixel_b.y(), 0.05);
  // Through the affine map at the bead's height, the displacement is (v_z, v_x) dt; the only
  // departure is the scale change of the bead's own y motion, |v_y| dt / depth (4e-5 here).
  const ChuteFromImage map = FitChuteFromImage(camera, bead.centre.y());
  const Eigen::Vector2d d = seen.pixel_b - seen.pixel_a;
  const Eigen::Vector2d chute = map.ChuteDisplacement(d.x(), d.y());
  const double displacement_px = bead.velocity.norm() * dt * map.px_per_m;  // ~4.9 px
  EXPECT_NEAR(chute.x() * map.px_per_m, bead.velocity.z() * dt * map.px_per_m,
              1e-3 * displacement_px);
  EXPECT_NEAR(chute.y() * map.px_per_m, bead.velocity.x() * dt * map.px_per_m,
              1e-3 * displacement_px);
}

// A bead hidden behind another in both frames is not in the visible truth.
TEST(RenderPivPair, HiddenBeadsAreNotInTheTruth) {
  const PinholeCamera camera = PivCamera();
  const SceneRenderer renderer(camera, PlainRenderOptions());
  std::vector<Sphere> beads(2);
  beads[0].centre = {0, 0.015, 0};
  beads[0].id = 1;
  beads[1].centre = {0, 0.012, 0};  // straight below bead 1, wholly hidden
  beads[1].radius = 1.0e-3;
  beads[1].id = 2;
  for (auto& bead : beads) bead.velocity = {0, 0, 0.5};
  const PivPair pair = RenderPivPair(renderer, beads, 2e-3, 1);
  ASSERT_EQ(pair.visible.size(), 1u);
  EXPECT_EQ(pair.visible[0].id, 1);
}

TEST(SurfaceTruth, AveragesTheVisibleBeadsOfEachWindowByVisiblePixels) {
  SurfaceTruth truth({64, 32}, {16, 16});
  ASSERT_EQ(truth.nx(), 4);
  ASSERT_EQ(truth.ny(), 2);
  PivPair pair;
  auto add = [&](double x, double y, double u, int pixels) {
    PivPairParticle p;
    p.pixel_a = {x - u / 2, y};
    p.pixel_b = {x + u / 2, y};
    p.velocity = {0, 0, u};
    p.visible_pixels = pixels;
    pair.visible.push_back(p);
  };
  add(20, 5, 4.0, 30);   // window (1, 0)
  add(30, 10, 2.0, 10);  // window (1, 0)
  add(50, 20, 3.0, 5);   // window (3, 1)
  add(70, 20, 3.0, 5);   // outside
  truth.Add(pair);
  const auto nodes = truth.Nodes();
  ASSERT_EQ(nodes.size(), 8u);
  EXPECT_DOUBLE_EQ(nodes[1].x_px, 23.5);
  EXPECT_DOUBLE_EQ(nodes[1].y_px, 7.5);
  EXPECT_NEAR(nodes[1].u_px, (4.0 * 30 + 2.0 * 10) / 40, 1e-12);
  EXPECT_NEAR(nodes[1].velocity.z(), 3.5, 1e-12);
  EXPECT_EQ(nodes[1].beads, 2);
  EXPECT_NEAR(nodes[7].u_px, 3.0, 1e-12);
  EXPECT_EQ(nodes[0].weight, 0);
}

}  // namespace
}  // namespace chutelab::synth
