#include "chutelab/synth/scene_renderer.h"

#include <fmt/format.h>
#include <omp.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/imgproc.hpp>

#include "chutelab/core/error.h"

namespace chutelab::synth {

bool SceneRenderOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why != nullptr) *why = message;
    return false;
  };
  if (light_towards.norm() <= 0) return fail("light_towards must be a non-zero vector");
  if (ambient < 0 || diffuse < 0 || specular < 0)
    return fail("ambient, diffuse, specular must be >= 0");
  if (shininess <= 0) return fail(fmt::format("shininess = {}: must be > 0", shininess));
  if (exposure_s < 0) return fail(fmt::format("exposure_s = {}: must be >= 0", exposure_s));
  if (blur_samples < 1) return fail(fmt::format("blur_samples = {}: must be >= 1", blur_samples));
  if (supersample < 1 || supersample > 8) {
    return fail(fmt::format("supersample = {}: must be 1 to 8", supersample));
  }
  if (defocus_sigma_px < 0) return fail("defocus_sigma_px must be >= 0");
  if (vignetting < 0 || vignetting >= 1) return fail("vignetting must be in [0, 1)");
  if (noise_sigma < 0) return fail("noise_sigma must be >= 0");
  if (full_scale <= 0) return fail("full_scale must be > 0");
  if (bit_depth != 8 && bit_depth != 12 && bit_depth != 16) {
    return fail(fmt::format("bit_depth = {}: must be 8, 12 or 16", bit_depth));
  }
  if (wall.radius_m <= 0) return fail("wall.radius_m must be > 0");
  if (bead_rgb.minCoeff() < 0 || tracer_rgb.minCoeff() < 0) {
    return fail("bead_rgb and tracer_rgb must be >= 0");
  }
  if (bayer != BayerPattern::kNone && !colour) return fail("bayer needs colour: true");
  return true;
}

void ReadSceneRenderOptions(const ConfigNode& node, SceneRenderOptions* options) {
  node.Get("light_towards", &options->light_towards);
  node.Get("ambient", &options->ambient);
  node.Get("diffuse", &options->diffuse);
  node.Get("specular", &options->specular);
  node.Get("shininess", &options->shininess);
  node.Get("bead_albedo", &options->bead_albedo);
  node.Get("tracer_albedo", &options->tracer_albedo);
  node.Get("bulk_dimming", &options->bulk_dimming);
  node.Get("colour", &options->colour);
  node.Get("bead_rgb", &options->bead_rgb);
  node.Get("tracer_rgb", &options->tracer_rgb);
  node.GetEnum("bayer", &options->bayer, kBayerPatternNames);
  const ConfigNode wall = node.Child("wall");
  wall.Get("enabled", &options->wall.enabled);
  wall.Get("radius_m", &options->wall.radius_m);
  wall.Get("z_min_m", &options->wall.z_min_m);
  wall.Get("z_max_m", &options->wall.z_max_m);
  wall.Get("albedo", &options->wall.albedo);
  node.Get("exposure_s", &options->exposure_s);
  node.Get("blur_samples", &options->blur_samples);
  node.Get("supersample", &options->supersample);
  node.Get("defocus_sigma_px", &options->defocus_sigma_px);
  node.Get("vignetting", &options->vignetting);
  node.Get("noise_sigma", &options->noise_sigma);
  node.Get("full_scale", &options->full_scale);
  node.Get("bit_depth", &options->bit_depth);
  int seed = static_cast<int>(options->seed);
  node.Get("seed", &seed);
  options->seed = static_cast<std::uint64_t>(seed);
  std::string why;
  if (!options->IsValid(&why)) node.Fail("", why);
}

Eigen::Vector2d UndistortPixel(const PinholeCamera& camera, const Eigen::Vector2d& pixel) {
  const double a0 = (pixel.x() - camera.cx) / camera.fx;
  const double b0 = (pixel.y() - camera.cy) / camera.fy;
  // Fixed-point iteration on the Brown-Conrady model (as OpenCV's undistortPoints), then
  // Newton polish so strong distortion converges too.
  double a = a0, b = b0;
  for (int iteration = 0; iteration < 50; ++iteration) {
    const double r2 = a * a + b * b;
    const double radial = 1 + r2 * (camera.k1 + r2 * (camera.k2 + r2 * camera.k3));
    const double da = 2 * camera.p1 * a * b + camera.p2 * (r2 + 2 * a * a);
    const double db = camera.p1 * (r2 + 2 * b * b) + 2 * camera.p2 * a * b;
    const double a_next = (a0 - da) / radial;
    const double b_next = (b0 - db) / radial;
    const double change = std::abs(a_next - a) + std::abs(b_next - b);
    a = a_next;
    b = b_next;
    if (change < 1e-15) break;
  }
  return {a, b};
}

namespace {

// A camera seeing the same scene at `factor` times the resolution: sub-pixel j of pixel i sits
// at i + (j + 0.5) / factor - 0.5.
PinholeCamera Supersampled(const PinholeCamera& camera, int factor) {
  PinholeCamera fine = camera;
  fine.image_size = cv::Size(camera.image_size.width * factor, camera.image_size.height * factor);
  fine.fx = camera.fx * factor;
  fine.fy = camera.fy * factor;
  fine.cx = (camera.cx + 0.5) * factor - 0.5;
  fine.cy = (camera.cy + 0.5) * factor - 0.5;
  return fine;
}

constexpr int kBandRows = 32;

// Area of a closed polygon (shoelace), px^2.
double PolygonArea(const std::vector<Eigen::Vector2d>& points) {
  double twice = 0;
  for (std::size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector2d& a = points[i];
    const Eigen::Vector2d& b = points[(i + 1) % points.size()];
    twice += a.x() * b.y() - b.x() * a.y();
  }
  return 0.5 * std::abs(twice);
}

}  // namespace

std::vector<Eigen::Vector2d> SphereOutline(const PinholeCamera& camera,
                                           const Eigen::Vector3d& centre, double radius,
                                           int points) {
  const Eigen::Vector3d eye = camera.Centre();
  const Eigen::Vector3d to_centre = centre - eye;
  const double distance = to_centre.norm();
  const Eigen::Vector3d axis_cam = camera.rotation_camera_from_world * to_centre;
  if (distance <= radius || axis_cam.z() <= 0) return {};
  // The rays touching the sphere meet it on a circle about the line of sight.
  const Eigen::Vector3d w = to_centre / distance;
  const Eigen::Vector3d u = w.unitOrthogonal();
  const Eigen::Vector3d v = w.cross(u);
  const double along = (distance * distance - radius * radius) / distance;
  const double circle_radius = radius * std::sqrt(distance * distance - radius * radius) / distance;
  std::vector<Eigen::Vector2d> outline;
  outline.reserve(static_cast<std::size_t>(points));
  for (int k = 0; k < points; ++k) {
    const double angle = 2 * M_PI * k / points;
    const Eigen::Vector3d touch =
        eye + along * w + circle_radius * (std::cos(angle) * u + std::sin(angle) * v);
    if ((camera.rotation_camera_from_world * (touch - eye)).z() <= 0) return {};
    outline.push_back(camera.Project(touch));
  }
  return outline;
}

SceneRenderer::SceneRenderer(const PinholeCamera& camera, SceneRenderOptions options)
    : camera_(camera), options_(std::move(options)) {
  std::string why;
  if (!options_.IsValid(&why)) throw InputError("render options: " + why);
  if (camera.image_size.width <= 0 || camera.image_size.height <= 0) {
    throw InputError("render: camera " + camera.name + " has an empty image size");
  }
  fine_camera_ = Supersampled(camera_, options_.supersample);
  const cv::Size size = fine_camera_.image_size;
  rays_.create(size, CV_32FC3);
#pragma omp parallel for schedule(static)
  for (int row = 0; row < size.height; ++row) {
    auto* out = rays_.ptr<cv::Vec3f>(row);
    for (int col = 0; col < size.width; ++col) {
      const Eigen::Vector2d ab = UndistortPixel(fine_camera_, Eigen::Vector2d(col, row));
      const Eigen::Vector3d ray = Eigen::Vector3d(ab.x(), ab.y(), 1.0).normalized();
      out[col] = cv::Vec3f(static_cast<float>(ray.x()), static_cast<float>(ray.y()),
                           static_cast<float>(ray.z()));
    }
  }
}

cv::Mat SceneRenderer::RenderRadiance(std::span<const Sphere> spheres, double time_offset_s,
                                      cv::Mat* id_buffer) const {
  const cv::Size size = fine_camera_.image_size;
  const Eigen::Matrix3d& rotation = fine_camera_.rotation_camera_from_world;
  const Eigen::Vector3d& translation = fine_camera_.translation_camera_from_world;
  const Eigen::Vector3d light = options_.light_towards.normalized();
  const Eigen::Vector3d centre_world = fine_camera_.Centre();

  // Spheres in camera coordinates with their image bounding boxes, binned into row bands.
  struct Placed {
    Eigen::Vector3d centre;
    double radius;
    int index;
    int col0, col1, row0, row1;
  };
  std::vector<Placed> placed;
  placed.reserve(spheres.size());
  for (std::size_t i = 0; i < spheres.size(); ++i) {
    const Sphere& sphere = spheres[i];
    const Eigen::Vector3d world = sphere.centre + sphere.velocity * time_offset_s;
    const Eigen::Vector3d c = rotation * world + translation;
    if (c.z() <= sphere.radius * 1.01) continue;  // behind or around the camera
    const Eigen::Vector2d pixel = fine_camera_.Project(world);
    if (!std::isfinite(pixel.x()) || !std::isfinite(pixel.y())) continue;
    // Projected radius with a generous margin for distortion and perspective.
    const double r_px =
        1.4 * std::max(fine_camera_.fx, fine_camera_.fy) * sphere.radius / (c.z() - sphere.radius) +
        3;
    const int col0 = std::max(0, static_cast<int>(std::floor(pixel.x() - r_px)));
    const int col1 = std::min(size.width - 1, static_cast<int>(std::ceil(pixel.x() + r_px)));
    const int row0 = std::max(0, static_cast<int>(std::floor(pixel.y() - r_px)));
    const int row1 = std::min(size.height - 1, static_cast<int>(std::ceil(pixel.y() + r_px)));
    if (col0 > col1 || row0 > row1) continue;
    placed.push_back({c, sphere.radius, static_cast<int>(i), col0, col1, row0, row1});
  }
  const int bands = (size.height + kBandRows - 1) / kBandRows;
  std::vector<std::vector<int>> in_band(static_cast<std::size_t>(bands));
  for (std::size_t p = 0; p < placed.size(); ++p) {
    for (int band = placed[p].row0 / kBandRows; band <= placed[p].row1 / kBandRows; ++band) {
      in_band[static_cast<std::size_t>(band)].push_back(static_cast<int>(p));
    }
  }

  const int channels = options_.colour ? 3 : 1;
  cv::Mat radiance(size, CV_32FC(channels), cv::Scalar::all(0));
  cv::Mat ids(size, CV_32SC1, cv::Scalar(-1));
  // Per channel (BGR): a grey bead reflects its albedo in the one channel.
  auto albedo_of = [&](const Sphere& sphere) -> Eigen::Vector3d {
    if (options_.colour) {
      const Eigen::Vector3d& rgb = sphere.tracer ? options_.tracer_rgb : options_.bead_rgb;
      return {rgb.z(), rgb.y(), rgb.x()};
    }
    const double grey =
        sphere.tracer ? options_.tracer_albedo : options_.bead_albedo * options_.bulk_dimming;
    return Eigen::Vector3d::Constant(grey);
  };
  const ChuteWall& wall = options_.wall;
#pragma omp parallel for schedule(dynamic, 1)
  for (int band = 0; band < bands; ++band) {
    const int row_begin = band * kBandRows;
    const int row_end = std::min(size.height, row_begin + kBandRows);
    std::vector<float> depth(static_cast<std::size_t>((row_end - row_begin) * size.width),
                             std::numeric_limits<float>::infinity());
    // The wall first: it fills the depth buffer that spheres must beat.
    for (int row = row_begin; row < row_end; ++row) {
      const auto* ray = rays_.ptr<cv::Vec3f>(row);
      float* out = radiance.ptr<float>(row);
      for (int col = 0; col < size.width; ++col) {
        if (!wall.enabled) break;
        const Eigen::Vector3d d_cam(ray[col][0], ray[col][1], ray[col][2]);
        const Eigen::Vector3d d = rotation.transpose() * d_cam;
        const Eigen::Vector3d o = centre_world;
        // (o.x + t d.x)^2 + (o.y - R + t d.y)^2 = R^2, lower half y <= R, z within the chute.
        const double R = wall.radius_m;
        const double qa = d.x() * d.x() + d.y() * d.y();
        if (qa < 1e-18) continue;
        const double oy = o.y() - R;
        const double qb = 2 * (o.x() * d.x() + oy * d.y());
        const double qc = o.x() * o.x() + oy * oy - R * R;
        const double disc = qb * qb - 4 * qa * qc;
        if (disc < 0) continue;
        const double sq = std::sqrt(disc);
        for (const double t : {(-qb - sq) / (2 * qa), (-qb + sq) / (2 * qa)}) {
          if (t <= 0) continue;
          const Eigen::Vector3d p = o + t * d;
          if (p.y() > R || p.z() < wall.z_min_m || p.z() > wall.z_max_m) continue;
          const Eigen::Vector3d n = Eigen::Vector3d(-p.x(), R - p.y(), 0).normalized();
          const double lambert = std::abs(n.dot(light));
          const auto value =
              static_cast<float>(wall.albedo * (options_.ambient + options_.diffuse * lambert));
          for (int ch = 0; ch < channels; ++ch) out[col * channels + ch] = value;
          depth[static_cast<std::size_t>((row - row_begin) * size.width + col)] =
              static_cast<float>(t);
          ids.at<int>(row, col) = -2;
          break;
        }
      }
    }
    // Depth first, shading after: each pixel is shaded once, by the sphere in front (the bed
    // is many beads deep, and shading every sphere that was in front so far cost about 40 % of a
    // frame). The winner and the shade are those of shading as it goes, to the bit.
    std::vector<int> front(depth.size(), -1);
    for (const int p : in_band[static_cast<std::size_t>(band)]) {
      const Placed& s = placed[static_cast<std::size_t>(p)];
      const double c2 = s.centre.squaredNorm() - s.radius * s.radius;
      for (int row = std::max(row_begin, s.row0); row <= std::min(row_end - 1, s.row1); ++row) {
        const auto* ray = rays_.ptr<cv::Vec3f>(row);
        float* z = depth.data() + static_cast<std::size_t>((row - row_begin) * size.width);
        int* in_front = front.data() + static_cast<std::size_t>((row - row_begin) * size.width);
        for (int col = s.col0; col <= s.col1; ++col) {
          const Eigen::Vector3d d(ray[col][0], ray[col][1], ray[col][2]);
          const double dc = d.dot(s.centre);
          const double disc = dc * dc - c2;
          if (disc < 0) continue;
          const double t = dc - std::sqrt(disc);
          if (t <= 0 || t >= z[col]) continue;
          z[col] = static_cast<float>(t);
          in_front[col] = p;
        }
      }
    }
    for (int row = row_begin; row < row_end; ++row) {
      const auto* ray = rays_.ptr<cv::Vec3f>(row);
      float* out = radiance.ptr<float>(row);
      int* id = ids.ptr<int>(row);
      const int* in_front = front.data() + static_cast<std::size_t>((row - row_begin) * size.width);
      for (int col = 0; col < size.width; ++col) {
        if (in_front[col] < 0) continue;
        const Placed& s = placed[static_cast<std::size_t>(in_front[col])];
        const Eigen::Vector3d albedo = albedo_of(spheres[static_cast<std::size_t>(s.index)]);
        const double c2 = s.centre.squaredNorm() - s.radius * s.radius;
        const Eigen::Vector3d d(ray[col][0], ray[col][1], ray[col][2]);
        const double dc = d.dot(s.centre);
        const double t = dc - std::sqrt(dc * dc - c2);
        const Eigen::Vector3d normal_cam = (t * d - s.centre) / s.radius;
        const Eigen::Vector3d normal = rotation.transpose() * normal_cam;
        const Eigen::Vector3d view = -(rotation.transpose() * d);
        const double lambert = std::max(0.0, normal.dot(light));
        const Eigen::Vector3d half = (light + view).normalized();
        const double highlight = std::pow(std::max(0.0, normal.dot(half)), options_.shininess);
        const double shade = options_.ambient + options_.diffuse * lambert;
        for (int ch = 0; ch < channels; ++ch) {
          out[col * channels + ch] =
              static_cast<float>(albedo[ch] * shade + options_.specular * highlight);
        }
        id[col] = s.index;
      }
    }
  }
  if (id_buffer != nullptr) *id_buffer = ids;
  return radiance;
}

cv::Mat SceneRenderer::ToSensor(const cv::Mat& fine_radiance, std::uint64_t noise_seed) const {
  cv::Mat radiance;
  if (options_.supersample > 1) {
    cv::resize(fine_radiance, radiance, camera_.image_size, 0, 0, cv::INTER_AREA);
  } else {
    radiance = fine_radiance;
  }
  if (options_.defocus_sigma_px > 0) {
    cv::GaussianBlur(radiance, radiance, cv::Size(), options_.defocus_sigma_px,
                     options_.defocus_sigma_px, cv::BORDER_REPLICATE);
  }
  if (options_.vignetting > 0) {
    const double half_w = 0.5 * (radiance.cols - 1), half_h = 0.5 * (radiance.rows - 1);
    const double corner2 = half_w * half_w + half_h * half_h;
    const int channels = radiance.channels();
    for (int row = 0; row < radiance.rows; ++row) {
      float* out = radiance.ptr<float>(row);
      for (int col = 0; col < radiance.cols; ++col) {
        const double r2 = (col - half_w) * (col - half_w) + (row - half_h) * (row - half_h);
        const auto gain = static_cast<float>(1 - options_.vignetting * r2 / corner2);
        for (int ch = 0; ch < channels; ++ch) out[col * channels + ch] *= gain;
      }
    }
  }
  const double max_value = std::pow(2.0, options_.bit_depth) - 1;
  cv::Mat counts = radiance * (max_value / options_.full_scale);
  if (options_.noise_sigma > 0) {
    cv::Mat noise(counts.size(), counts.type());
    cv::RNG rng(noise_seed);
    rng.fill(noise, cv::RNG::NORMAL, 0.0, options_.noise_sigma * max_value);
    counts += noise;
  }
  cv::Mat image;
  counts.convertTo(image, options_.bit_depth == 8 ? CV_8U : CV_16U);  // rounds and saturates
  if (options_.bit_depth == 12) image = cv::min(image, cv::Scalar::all(4095));
  if (options_.bayer != BayerPattern::kNone) return Mosaic(image, options_.bayer);
  return image;
}

cv::Mat SceneRenderer::Render(std::span<const Sphere> spheres,
                              std::vector<VisibleSphere>* visible) const {
  return Render(spheres, visible, options_.seed);
}

cv::Mat SceneRenderer::Render(std::span<const Sphere> spheres, std::vector<VisibleSphere>* visible,
                              std::uint64_t noise_seed) const {
  const int samples = options_.exposure_s > 0 ? options_.blur_samples : 1;
  cv::Mat accumulated;
  cv::Mat ids;
  for (int k = 0; k < samples; ++k) {
    const double offset = samples == 1 ? 0.0 : options_.exposure_s * ((k + 0.5) / samples - 0.5);
    cv::Mat sample_ids;
    cv::Mat radiance = RenderRadiance(spheres, offset, samples == 1 ? &ids : nullptr);
    accumulated = k == 0 ? radiance : accumulated + radiance;
  }
  if (samples > 1) {
    accumulated /= samples;
    if (visible != nullptr) RenderRadiance(spheres, 0.0, &ids);
  }
  if (visible != nullptr) {
    visible->clear();
    std::vector<int> counts(spheres.size(), 0);
    for (int row = 0; row < ids.rows; ++row) {
      const int* id = ids.ptr<int>(row);
      for (int col = 0; col < ids.cols; ++col) {
        if (id[col] >= 0) ++counts[static_cast<std::size_t>(id[col])];
      }
    }
    const int per_pixel = options_.supersample * options_.supersample;
    for (std::size_t i = 0; i < spheres.size(); ++i) {
      if (counts[i] == 0) continue;
      VisibleSphere seen{spheres[i].id, camera_.Project(spheres[i].centre),
                         (counts[i] + per_pixel - 1) / per_pixel, spheres[i].tracer};
      seen.disc_px = PolygonArea(SphereOutline(camera_, spheres[i].centre, spheres[i].radius));
      if (seen.disc_px > 0) {
        seen.visible_share =
            std::min(1.0, static_cast<double>(counts[i]) / per_pixel / seen.disc_px);
      }
      visible->push_back(seen);
    }
  }
  return ToSensor(accumulated, noise_seed);
}

}  // namespace chutelab::synth
