#include "chutelab/synth/scene_renderer.h"

#include <gtest/gtest.h>
#include <omp.h>

#include "chutelab/core/error.h"

#include "plain_render_options.h"

namespace chutelab::synth {
namespace {

// A camera 0.3 m above the chute looking straight down (-y), image x along the chute's x.
PinholeCamera TopCamera(cv::Size size = {160, 120}) {
  return PinholeCamera::LookAt({0, 0.3, 0.2}, {0, 0, 0.2}, {0, 0, 1}, 800, size);
}

// Centroid and area (px) of the non-zero part of an 8-bit image, intensity-weighted.
struct Blob {
  double x = 0, y = 0, area = 0;
};
Blob Measure(const cv::Mat& image) {
  Blob blob;
  double total = 0;
  for (int r = 0; r < image.rows; ++r) {
    for (int c = 0; c < image.cols; ++c) {
      const double w = image.at<std::uint8_t>(r, c) / 255.0;
      blob.x += w * c;
      blob.y += w * r;
      total += w;
    }
  }
  blob.x /= total;
  blob.y /= total;
  blob.area = total;
  return blob;
}

TEST(SceneRenderer, SphereAppearsAtItsProjectionWithItsSize) {
  const PinholeCamera camera = TopCamera();
  const SceneRenderer renderer(camera, PlainRenderOptions());
  Sphere sphere;
  sphere.centre = {0.00123, 0.02, 0.2071};
  sphere.radius = 1.5e-3;
  std::vector<VisibleSphere> visible;
  const cv::Mat image = renderer.Render(std::span(&sphere, 1), &visible);
  ASSERT_EQ(image.type(), CV_8UC1);
  const Blob blob = Measure(image);
  const Eigen::Vector2d truth = camera.Project(sphere.centre);
  EXPECT_NEAR(blob.x, truth.x(), 0.02);
  EXPECT_NEAR(blob.y, truth.y(), 0.02);
  // The silhouette of a sphere at distance D: radius f r / sqrt(D^2 - r^2) px.
  const double distance = (sphere.centre - camera.Centre()).norm();
  const double r_px = camera.fx * sphere.radius / std::sqrt(distance * distance - 1.5e-3 * 1.5e-3);
  EXPECT_NEAR(blob.area, M_PI * r_px * r_px, 0.01 * M_PI * r_px * r_px);
  ASSERT_EQ(visible.size(), 1u);
  EXPECT_NEAR(visible[0].visible_pixels, M_PI * r_px * r_px, 0.05 * M_PI * r_px * r_px);
}

TEST(SceneRenderer, NearestSurfaceWins) {
  const PinholeCamera camera = TopCamera();
  SceneRenderOptions options = PlainRenderOptions();
  options.supersample = 1;
  const SceneRenderer renderer(camera, options);
  std::vector<Sphere> spheres(2);
  spheres[0].centre = {0, 0.01, 0.2};  // lower
  spheres[1].centre = {0, 0.05, 0.2};  // nearer to the camera, hides the other
  cv::Mat ids;
  renderer.RenderRadiance(spheres, 0, &ids);
  const Eigen::Vector2d centre = camera.Project(spheres[0].centre);
  EXPECT_EQ(ids.at<int>(static_cast<int>(std::lround(centre.y())),
                        static_cast<int>(std::lround(centre.x()))),
            1);
  std::vector<VisibleSphere> visible;
  renderer.Render(spheres, &visible);
  ASSERT_EQ(visible.size(), 1u);
  EXPECT_EQ(visible[0].id, spheres[1].id);
}

TEST(SceneRenderer, UndistortInvertsDistortion) {
  PinholeCamera camera = TopCamera({640, 480});
  camera.k1 = -0.25;
  camera.k2 = 0.08;
  camera.p1 = 0.001;
  camera.p2 = -0.0015;
  for (const Eigen::Vector3d& world :
       {Eigen::Vector3d(0.05, 0.0, 0.26), Eigen::Vector3d(-0.07, 0.01, 0.15),
        Eigen::Vector3d(0.0, 0.0, 0.2)}) {
    const Eigen::Vector2d pixel = camera.Project(world);
    const Eigen::Vector2d ab = UndistortPixel(camera, pixel);
    const Eigen::Vector3d c =
        camera.rotation_camera_from_world * world + camera.translation_camera_from_world;
    EXPECT_NEAR(ab.x(), c.x() / c.z(), 1e-12);
    EXPECT_NEAR(ab.y(), c.y() / c.z(), 1e-12);
  }
}

TEST(SceneRenderer, ResultDoesNotDependOnThreadCount) {
  const PinholeCamera camera = TopCamera({200, 150});
  SceneRenderOptions options;  // wall, highlights, noise: everything on
  options.noise_sigma = 0.02;
  options.defocus_sigma_px = 0.7;
  options.vignetting = 0.2;
  std::vector<Sphere> spheres;
  for (int i = 0; i < 200; ++i) {
    Sphere s;
    s.centre = {-0.03 + 0.003 * (i % 20), 0.001 * (i % 7), 0.17 + 0.003 * (i / 20)};
    s.tracer = i % 13 == 0;
    s.id = i;
    spheres.push_back(s);
  }
  const int threads = omp_get_max_threads();
  omp_set_num_threads(1);
  const cv::Mat one = SceneRenderer(camera, options).Render(spheres);
  omp_set_num_threads(2);
  const cv::Mat two = SceneRenderer(camera, options).Render(spheres);
  omp_set_num_threads(threads);
  EXPECT_EQ(cv::countNonZero(one != two), 0);
}

TEST(SceneRenderer, MotionBlurIsCentredOnTheMidExposurePosition) {
  const PinholeCamera camera = TopCamera();
  SceneRenderOptions options = PlainRenderOptions();
  options.exposure_s = 2e-3;
  options.blur_samples = 16;
  const SceneRenderer renderer(camera, options);
  Sphere sphere;
  sphere.centre = {0, 0.02, 0.2};
  sphere.velocity = {2.0, 0, 0};  // 4 mm during the exposure
  const Blob blob = Measure(renderer.Render(std::span(&sphere, 1)));
  const Eigen::Vector2d truth = camera.Project(sphere.centre);
  EXPECT_NEAR(blob.x, truth.x(), 0.05);
  EXPECT_NEAR(blob.y, truth.y(), 0.05);
}

TEST(SceneRenderer, BitDepthsAndSaturation) {
  const PinholeCamera camera = TopCamera();
  SceneRenderOptions options = PlainRenderOptions();
  options.full_scale = 0.5;  // the bead's radiance 1.0 saturates
  options.bit_depth = 12;
  Sphere sphere;
  sphere.centre = {0, 0.02, 0.2};
  const cv::Mat image = SceneRenderer(camera, options).Render(std::span(&sphere, 1));
  ASSERT_EQ(image.type(), CV_16UC1);
  double max_value = 0;
  cv::minMaxLoc(image, nullptr, &max_value);
  EXPECT_EQ(max_value, 4095);
}

TEST(SceneRenderer, BadOptionsAreInputErrors) {
  SceneRenderOptions options;
  options.bit_depth = 10;
  EXPECT_THROW(SceneRenderer(TopCamera(), options), InputError);
  options = SceneRenderOptions();
  options.blur_samples = 0;
  EXPECT_THROW(SceneRenderer(TopCamera(), options), InputError);
  EXPECT_THROW(SceneRenderer(PinholeCamera::LookAt({0, 1, 0}, {0, 0, 0}, {0, 0, 1}, 100, {0, 0}),
                             SceneRenderOptions()),
               InputError);
}

TEST(SceneRenderer, EmptySceneShowsTheWallOnly) {
  const PinholeCamera camera = TopCamera();
  SceneRenderOptions options;
  const cv::Mat image = SceneRenderer(camera, options).Render({});
  // The camera looks down into the chute: the centre sees the wall's bottom line.
  EXPECT_GT(image.at<std::uint8_t>(60, 80), 0);
  options.wall.enabled = false;
  const cv::Mat black = SceneRenderer(camera, options).Render({});
  EXPECT_EQ(cv::countNonZero(black), 0);
}

// The point `distance` from the camera centre on the line of sight of `pixel` (no distortion).
Eigen::Vector3d PointOnRay(const PinholeCamera& camera, const Eigen::Vector2d& pixel,
                           double distance) {
  const Eigen::Vector3d in_camera((pixel.x() - camera.cx) / camera.fx,
                                  (pixel.y() - camera.cy) / camera.fy, 1);
  return camera.Centre() +
         distance * (camera.rotation_camera_from_world.transpose() * in_camera).normalized();
}

TEST(SceneRenderer, ColourBeadsReflectTheirOwnAlbedoAndTheMosaicSamplesThem) {
  const PinholeCamera camera = TopCamera();
  SceneRenderOptions options = PlainRenderOptions();
  options.colour = true;
  options.bead_rgb = {0.8, 0.8, 0.8};
  options.tracer_rgb = {0.2, 0.4, 1.0};
  std::vector<Sphere> spheres(2);
  spheres[0].centre = {-0.01, 0.02, 0.2};
  spheres[1].centre = {0.01, 0.02, 0.2};
  spheres[1].tracer = true;
  const cv::Mat image = SceneRenderer(camera, options).Render(spheres);
  ASSERT_EQ(image.type(), CV_8UC3);
  const auto at = [&](const Sphere& s) {
    const Eigen::Vector2d p = camera.Project(s.centre);
    return image.at<cv::Vec3b>(static_cast<int>(std::lround(p.y())),
                               static_cast<int>(std::lround(p.x())));
  };
  // BGR in memory: flat shading (ambient 1) gives albedo x 255 per channel.
  EXPECT_EQ(at(spheres[0]), cv::Vec3b(204, 204, 204));
  EXPECT_EQ(at(spheres[1]), cv::Vec3b(255, 102, 51));
  options.bayer = BayerPattern::kRggb;
  const cv::Mat raw = SceneRenderer(camera, options).Render(spheres);
  ASSERT_EQ(raw.type(), CV_8UC1);
  EXPECT_EQ(cv::norm(raw, Mosaic(image, BayerPattern::kRggb), cv::NORM_INF), 0);
  options.colour = false;
  EXPECT_THROW(SceneRenderer(camera, options), InputError);  // a mosaic needs colour
}

TEST(SceneRenderer, VisibleShareIsTheUnhiddenPartOfTheWholeDisc) {
  const PinholeCamera camera = TopCamera();
  SceneRenderOptions options = PlainRenderOptions();
  const SceneRenderer renderer(camera, options);
  // Alone: the whole disc.
  Sphere lone;
  lone.centre = {0.002, 0.02, 0.2};
  std::vector<VisibleSphere> visible;
  renderer.Render(std::span(&lone, 1), &visible);
  ASSERT_EQ(visible.size(), 1u);
  const double distance = (lone.centre - camera.Centre()).norm();
  const double r_px = camera.fx * lone.radius / std::sqrt(distance * distance - 2.25e-6);
  EXPECT_NEAR(visible[0].disc_px, M_PI * r_px * r_px, 0.003 * M_PI * r_px * r_px);
  EXPECT_NEAR(visible[0].visible_share, 1.0, 0.01);
  // Half hidden: a nearer sphere of the same size one radius across covers the lens-shaped
  // overlap of two discs one radius apart, (2 pi / 3 - sqrt(3) / 2) r^2 of pi r^2 (39.1 %).
  std::vector<Sphere> pair(2);
  pair[0].centre = lone.centre;
  pair[0].id = 0;
  // The nearer one (98 % of the distance and of the radius: the same disc in px) is seen one
  // disc radius to the side.
  const Eigen::Vector2d pixel = camera.Project(lone.centre);
  const double lone_distance = (lone.centre - camera.Centre()).norm();
  pair[1].centre = PointOnRay(camera, pixel + Eigen::Vector2d(r_px, 0), 0.98 * lone_distance);
  pair[1].radius = 0.98 * lone.radius;
  pair[1].id = 1;
  renderer.Render(pair, &visible);
  ASSERT_EQ(visible.size(), 2u);
  const double hidden = (2 * M_PI / 3 - std::sqrt(3.0) / 2) / M_PI;
  for (const VisibleSphere& v : visible) {
    if (v.id == 0) {
      EXPECT_NEAR(v.visible_share, 1 - hidden, 0.03);
    } else {
      EXPECT_NEAR(v.visible_share, 1.0, 0.01);
    }
  }
  // Cut by the image border: the share counts the disc outside the image as unseen.
  Sphere edge;
  edge.centre = PointOnRay(camera, {-0.5, pixel.y()}, lone_distance);  // on the left edge
  renderer.Render(std::span(&edge, 1), &visible);
  ASSERT_EQ(visible.size(), 1u);
  EXPECT_NEAR(visible[0].visible_share, 0.5, 0.04);
}

}  // namespace
}  // namespace chutelab::synth
