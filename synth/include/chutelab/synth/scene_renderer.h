// Renders what a lab camera records of a granular flow: shaded spheres with occlusion (the
// nearest surface wins), the chute wall behind them, tracers with their own brightness, motion
// blur over the exposure, defocus, vignetting, sensor noise and quantisation. Used to turn DEM
// snapshots into PIV and PTV images whose every answer is known. In colour, beads and tracers
// have their own RGB albedo (the lab's blue tracers among clear beads) and the sensor writes
// BGR images or the Bayer mosaic a colour high-speed camera stores.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "chutelab/core/config.h"
#include "chutelab/core/image.h"
#include "chutelab/synth/camera.h"

namespace chutelab::synth {

struct Sphere {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();    // m, chute frame
  Eigen::Vector3d velocity = Eigen::Vector3d::Zero();  // m/s, for motion blur
  double radius = 1.5e-3;                              // m
  bool tracer = false;
  std::int64_t id = 0;
};

// The semi-cylindrical chute of DESIGN.md: axis along z at height y = radius above the lowest
// line, open above y = radius.
struct ChuteWall {
  bool enabled = true;
  double radius_m = 0.035;
  double z_min_m = -0.1, z_max_m = 1.0;
  float albedo = 0.25f;  // dull, so beads stand out
};

struct SceneRenderOptions {
  // Lighting (world frame): a directional light plus ambient; Blinn-Phong highlights make the
  // glass beads' texture that PIV correlates.
  Eigen::Vector3d light_towards = Eigen::Vector3d(0.3, 1.0, -0.2);  // direction to the light
  double ambient = 0.15;
  double diffuse = 0.65;
  double specular = 0.5;
  double shininess = 60;
  float bead_albedo = 0.75f;
  float tracer_albedo = 1.0f;  // tracers: brighter (the lab's coloured beads)
  float bulk_dimming = 1.0f;   // < 1 renders bulk beads darker (tracer-only PTV views)
  // Colour: 3-channel images (BGR in memory, RGB in files); beads and tracers reflect these RGB
  // albedos (the grey albedos above are then unused), highlights and the wall stay white.
  bool colour = false;
  Eigen::Vector3d bead_rgb = Eigen::Vector3d(0.75, 0.75, 0.75);
  Eigen::Vector3d tracer_rgb = Eigen::Vector3d(0.15, 0.3, 0.9);
  // With colour: the sensor's single-channel Bayer mosaic instead of three channels.
  BayerPattern bayer = BayerPattern::kNone;
  ChuteWall wall;
  // Exposure: positions are swept over [-exposure/2, +exposure/2] with `blur_samples` sub-frames.
  double exposure_s = 0;
  int blur_samples = 1;
  // Anti-aliasing: each pixel integrates supersample x supersample rays (box filter), so
  // sub-pixel motion shows in the image as it does on a real sensor.
  int supersample = 2;
  // Optics and sensor.
  double defocus_sigma_px = 0;
  double vignetting = 0;    // relative darkening at the image corners (0 = none)
  double noise_sigma = 0;   // Gaussian noise, fraction of full scale
  double full_scale = 1.0;  // radiance that saturates the sensor
  int bit_depth = 8;        // 8, 12 (stored in 16-bit) or 16
  std::uint64_t seed = 1;

  bool IsValid(std::string* why) const;
};

void ReadSceneRenderOptions(const ConfigNode& node, SceneRenderOptions* options);

// Where each visible sphere appears: the projected centre, how many pixels show it, and which
// share of its whole disc (the projected outline, occluders and the image border ignored) that
// is, so a test can select the beads a camera sees well.
struct VisibleSphere {
  std::int64_t id = 0;
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
  int visible_pixels = 0;
  bool tracer = false;
  double disc_px = 0;        // area of the whole disc, px^2
  double visible_share = 0;  // visible area / disc_px, in [0, 1]
};

// The outline of a sphere as `camera` sees it: the projections of `points` points of the circle
// where the rays from the camera centre touch the sphere (distortion included). Empty when the
// camera is inside the sphere or the sphere is behind it.
std::vector<Eigen::Vector2d> SphereOutline(const PinholeCamera& camera,
                                           const Eigen::Vector3d& centre, double radius,
                                           int points = 64);

class SceneRenderer {
 public:
  // Precomputes each pixel's line of sight (undistorted) once per camera.
  SceneRenderer(const PinholeCamera& camera, SceneRenderOptions options);

  // Renders the spheres at time offset 0 (motion blur sweeps around it). `visible`, if given,
  // receives the spheres seen at the exposure midpoint. Thread count from OpenMP; the result
  // does not depend on it.
  cv::Mat Render(std::span<const Sphere> spheres,
                 std::vector<VisibleSphere>* visible = nullptr) const;
  // The same with the sensor noise drawn from `noise_seed` instead of options.seed, so the
  // frames of a sequence carry independent noise.
  cv::Mat Render(std::span<const Sphere> spheres, std::vector<VisibleSphere>* visible,
                 std::uint64_t noise_seed) const;

  // Linear radiance image (CV_32FC1, or CV_32FC3 in colour; before optics and sensor), for tests.
  cv::Mat RenderRadiance(std::span<const Sphere> spheres, double time_offset_s,
                         cv::Mat* id_buffer = nullptr) const;

  const PinholeCamera& camera() const { return camera_; }

 private:
  cv::Mat ToSensor(const cv::Mat& radiance, std::uint64_t noise_seed) const;
  PinholeCamera camera_;
  PinholeCamera fine_camera_;  // the camera at supersampled resolution
  SceneRenderOptions options_;
  cv::Mat rays_;  // CV_32FC3: unit ray direction per pixel, camera frame
};

// Inverse of the camera's distortion: normalised undistorted (a, b) for a pixel.
Eigen::Vector2d UndistortPixel(const PinholeCamera& camera, const Eigen::Vector2d& pixel);

}  // namespace chutelab::synth
