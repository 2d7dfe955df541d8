#include "chutelab/synth/dot_plate.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <opencv2/imgproc.hpp>
#include <random>

namespace chutelab::synth {

Eigen::Vector3d DotPlateGeometry::World(int row, int col, double z_m) const {
  return {origin.x() + pitch_m * col, origin.y() + pitch_m * row, z_m};
}

double DotPlateGeometry::DiameterOf(int row, int col) const {
  for (const auto& m : markers) {
    if (m.row == row && m.col == col) return m.diameter_m;
  }
  return dot_diameter_m;
}

namespace {

constexpr int kSupersample = 16;
constexpr int kBoundaryPoints = 256;

}  // namespace

DotPlateImage RenderDotPlate(const PinholeCamera& camera, const DotPlateGeometry& plate, double z_m,
                             const DotPlateRender& render) {
  const cv::Size size = camera.image_size;
  DotPlateImage out;
  // Coverage of each pixel by dots (0..1), accumulated dot by dot on supersampled tiles.
  cv::Mat coverage(size, CV_32F, cv::Scalar(0));
  for (int row = 0; row < plate.rows; ++row) {
    for (int col = 0; col < plate.cols; ++col) {
      RenderedDot dot;
      dot.row = row;
      dot.col = col;
      dot.world = plate.World(row, col, z_m);
      const double radius = 0.5 * plate.DiameterOf(row, col);
      dot.marker = radius * 2 != plate.dot_diameter_m;
      if (camera.Depth(dot.world) <= 0) continue;
      dot.image = camera.Project(dot.world);
      std::vector<Eigen::Vector2d> boundary(kBoundaryPoints);
      Eigen::Vector2d lo(1e300, 1e300), hi = -lo;
      bool in_front = true;
      for (int k = 0; k < kBoundaryPoints; ++k) {
        const double angle = 2 * std::numbers::pi * k / kBoundaryPoints;
        const Eigen::Vector3d w =
            dot.world + radius * Eigen::Vector3d(std::cos(angle), std::sin(angle), 0);
        in_front = in_front && camera.Depth(w) > 0;
        boundary[k] = camera.Project(w);
        lo = lo.cwiseMin(boundary[k]);
        hi = hi.cwiseMax(boundary[k]);
      }
      if (!in_front) continue;
      // Area centroid of the boundary polygon (shoelace).
      double area2 = 0, cx = 0, cy = 0;
      for (int k = 0; k < kBoundaryPoints; ++k) {
        const Eigen::Vector2d& a = boundary[k];
        const Eigen::Vector2d& b = boundary[(k + 1) % kBoundaryPoints];
        const double cross = a.x() * b.y() - b.x() * a.y();
        area2 += cross;
        cx += (a.x() + b.x()) * cross;
        cy += (a.y() + b.y()) * cross;
      }
      dot.centroid = {cx / (3 * area2), cy / (3 * area2)};
      dot.visible =
          lo.x() >= 3 && lo.y() >= 3 && hi.x() <= size.width - 4 && hi.y() <= size.height - 4;
      out.dots.push_back(dot);
      // Tile covering the dot in whole pixels (pixel centres are integers).
      const int x0 = std::max(0, static_cast<int>(std::floor(lo.x())) - 1);
      const int y0 = std::max(0, static_cast<int>(std::floor(lo.y())) - 1);
      const int x1 = std::min(size.width, static_cast<int>(std::ceil(hi.x())) + 2);
      const int y1 = std::min(size.height, static_cast<int>(std::ceil(hi.y())) + 2);
      if (x1 <= x0 || y1 <= y0) continue;
      cv::Mat tile((y1 - y0) * kSupersample, (x1 - x0) * kSupersample, CV_8U, cv::Scalar(0));
      // Supersample (i, j) covers pixel coordinates x0 - 0.5 + (i + 0.5) / S; fillPoly with
      // 8 fractional bits fills the samples whose centres lie inside the polygon.
      constexpr int kShift = 8;
      std::vector<cv::Point> polygon(kBoundaryPoints);
      for (int k = 0; k < kBoundaryPoints; ++k) {
        const double u = (boundary[k].x() - x0 + 0.5) * kSupersample - 0.5;
        const double v = (boundary[k].y() - y0 + 0.5) * kSupersample - 0.5;
        polygon[k] = cv::Point(static_cast<int>(std::lround(u * (1 << kShift))),
                               static_cast<int>(std::lround(v * (1 << kShift))));
      }
      cv::fillPoly(tile, std::vector<std::vector<cv::Point>>{polygon}, cv::Scalar(255), cv::LINE_8,
                   kShift);
      cv::Mat tile_coverage;
      cv::resize(tile, tile_coverage, cv::Size(x1 - x0, y1 - y0), 0, 0, cv::INTER_AREA);
      cv::Mat roi = coverage(cv::Rect(x0, y0, x1 - x0, y1 - y0));
      cv::Mat as_float;
      tile_coverage.convertTo(as_float, CV_32F, 1.0 / 255);
      roi = cv::min(roi + as_float, 1.0);
    }
  }

  std::mt19937 rng(render.seed);
  // Dust: small irregular specks (a few touching discs); reflections: bright streaks.
  cv::Mat dust(size, CV_32F, cv::Scalar(0)), glare(size, CV_32F, cv::Scalar(0));
  std::uniform_real_distribution<double> ux(0, size.width), uy(0, size.height), u01(0, 1);
  for (int i = 0; i < render.dust_specks; ++i) {
    const cv::Point2d c(ux(rng), uy(rng));
    for (int k = 0; k < 3; ++k) {
      cv::circle(dust, c + cv::Point2d(3 * u01(rng), 3 * u01(rng)),
                 1 + static_cast<int>(2 * u01(rng)), cv::Scalar(1), cv::FILLED, cv::LINE_AA);
    }
    cv::line(dust, c, c + cv::Point2d(12 * u01(rng) + 4, 12 * u01(rng) + 4), cv::Scalar(1), 1,
             cv::LINE_AA);
  }
  for (int i = 0; i < render.reflections; ++i) {
    const cv::Point2d a(ux(rng), uy(rng));
    const double angle = 2 * std::numbers::pi * u01(rng);
    const cv::Point2d b = a + 60 * cv::Point2d(std::cos(angle), std::sin(angle));
    cv::line(glare, a, b, cv::Scalar(1), 3, cv::LINE_AA);
  }

  // Brightness: plate or dot level, vignetting and gradient, then blur and noise.
  cv::Mat image(size, CV_32F);
  const double half_diagonal = 0.5 * std::hypot(size.width - 1, size.height - 1);
  const double plate_level = render.dark_dots ? render.plate_level : render.dot_level;
  const double dot_level = render.dark_dots ? render.dot_level : render.plate_level;
  for (int y = 0; y < size.height; ++y) {
    float* out_row = image.ptr<float>(y);
    const float* c = coverage.ptr<float>(y);
    const float* d = dust.ptr<float>(y);
    const float* g = glare.ptr<float>(y);
    for (int x = 0; x < size.width; ++x) {
      const double r =
          std::hypot(x - 0.5 * (size.width - 1), y - 0.5 * (size.height - 1)) / half_diagonal;
      const double light =
          (1 - render.vignetting * r * r) * (1 + render.gradient * (double(x) / size.width - 0.5));
      double value = light * (plate_level + (dot_level - plate_level) * c[x]);
      value = value * (1 - 0.7 * std::min(1.0f, d[x])) + 0.2 * std::min(1.0f, g[x]);
      out_row[x] = static_cast<float>(value);
    }
  }
  if (render.blur_sigma_px > 0) cv::GaussianBlur(image, image, {0, 0}, render.blur_sigma_px);
  if (render.noise > 0) {
    std::normal_distribution<float> noise(0, static_cast<float>(render.noise));
    for (int y = 0; y < size.height; ++y) {
      float* row = image.ptr<float>(y);
      for (int x = 0; x < size.width; ++x) row[x] += noise(rng);
    }
  }
  const double full_scale = render.bit_depth == 16 ? 65535.0 : 255.0;
  image.convertTo(out.image, render.bit_depth == 16 ? CV_16U : CV_8U, full_scale);
  return out;
}

}  // namespace chutelab::synth
