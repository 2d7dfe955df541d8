#include "chutelab/synth/dem_render.h"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <numeric>
#include <unordered_map>

#include "chutelab/core/error.h"

namespace chutelab::synth {

std::vector<Sphere> SpheresOf(const dem::Snapshot& snapshot) {
  std::vector<Sphere> spheres(snapshot.size());
  for (std::size_t i = 0; i < spheres.size(); ++i) {
    const double* p = &snapshot.position[3 * i];
    const double* v = &snapshot.velocity[3 * i];
    spheres[i].centre = {p[0], p[1], p[2]};
    spheres[i].velocity = {v[0], v[1], v[2]};
    spheres[i].radius = snapshot.radius[i];
    spheres[i].id = snapshot.id[i];
  }
  return spheres;
}

Eigen::Vector3d BackProjectToPlaneY(const PinholeCamera& camera, const Eigen::Vector2d& pixel,
                                    double y_m) {
  const Eigen::Vector2d ab = UndistortPixel(camera, pixel);
  const Eigen::Vector3d d =
      camera.rotation_camera_from_world.transpose() * Eigen::Vector3d(ab.x(), ab.y(), 1);
  const Eigen::Vector3d o = camera.Centre();
  if (std::abs(d.y()) < 1e-12) {
    throw InputError("render: camera " + camera.name + " looks parallel to the surface plane");
  }
  return o + ((y_m - o.y()) / d.y()) * d;
}

Eigen::Vector2d ChuteFromImage::ChuteDisplacement(double dx_px, double dy_px) const {
  return {z_row.x() * dx_px + z_row.y() * dy_px, x_row.x() * dx_px + x_row.y() * dy_px};
}

ChuteFromImage FitChuteFromImage(const PinholeCamera& camera, double surface_y_m) {
  constexpr int kSteps = 17;
  const int w = camera.image_size.width, h = camera.image_size.height;
  Eigen::MatrixXd a(kSteps * kSteps, 3);
  Eigen::VectorXd bz(kSteps * kSteps), bx(kSteps * kSteps);
  int row = 0;
  for (int j = 0; j < kSteps; ++j) {
    for (int i = 0; i < kSteps; ++i) {
      const Eigen::Vector2d pixel((w - 1) * i / (kSteps - 1.0), (h - 1) * j / (kSteps - 1.0));
      const Eigen::Vector3d p = BackProjectToPlaneY(camera, pixel, surface_y_m);
      a.row(row) << pixel.x(), pixel.y(), 1.0;
      bz(row) = p.z();
      bx(row) = p.x();
      ++row;
    }
  }
  ChuteFromImage map;
  map.surface_y_m = surface_y_m;
  const auto qr = a.colPivHouseholderQr();
  map.z_row = qr.solve(bz);
  map.x_row = qr.solve(bx);
  const double det = map.z_row.x() * map.x_row.y() - map.z_row.y() * map.x_row.x();
  map.px_per_m = 1 / std::sqrt(std::abs(det));
  const Eigen::VectorXd rz = a * map.z_row - bz, rx = a * map.x_row - bx;
  map.rms_m = std::sqrt((rz.squaredNorm() + rx.squaredNorm()) / row);
  return map;
}

PivPair RenderPivPair(const SceneRenderer& renderer, std::span<const Sphere> beads, double dt_s,
                      std::uint64_t noise_seed) {
  std::vector<Sphere> shifted(beads.begin(), beads.end());
  PivPair pair;
  std::vector<VisibleSphere> seen_a, seen_b;
  for (std::size_t i = 0; i < shifted.size(); ++i) {
    shifted[i].centre = beads[i].centre - 0.5 * dt_s * beads[i].velocity;
  }
  pair.a = renderer.Render(shifted, &seen_a, noise_seed);
  for (std::size_t i = 0; i < shifted.size(); ++i) {
    shifted[i].centre = beads[i].centre + 0.5 * dt_s * beads[i].velocity;
  }
  pair.b = renderer.Render(shifted, &seen_b, noise_seed + 1);
  std::unordered_map<std::int64_t, std::size_t> index;
  for (std::size_t i = 0; i < beads.size(); ++i) index.emplace(beads[i].id, i);
  std::unordered_map<std::int64_t, int> pixels_b;
  for (const VisibleSphere& v : seen_b) pixels_b.emplace(v.id, v.visible_pixels);
  const PinholeCamera& camera = renderer.camera();
  for (const VisibleSphere& v : seen_a) {
    const auto in_b = pixels_b.find(v.id);
    if (in_b == pixels_b.end()) continue;
    const Sphere& bead = beads[index.at(v.id)];
    PivPairParticle p;
    p.id = v.id;
    p.pixel_a = camera.Project(bead.centre - 0.5 * dt_s * bead.velocity);
    p.pixel_b = camera.Project(bead.centre + 0.5 * dt_s * bead.velocity);
    p.velocity = bead.velocity;
    p.visible_pixels = std::min(v.visible_pixels, in_b->second);
    pair.visible.push_back(p);
  }
  return pair;
}

SurfaceTruth::SurfaceTruth(cv::Size image_size, SurfaceGridOptions grid) : grid_(grid) {
  if (grid.window_px < 1 || grid.step_px < 1) {
    throw InputError(fmt::format("render: truth grid window_px = {}, step_px = {}: must be >= 1",
                                 grid.window_px, grid.step_px));
  }
  nx_ = std::max(0, (image_size.width - grid.window_px) / grid.step_px + 1);
  ny_ = std::max(0, (image_size.height - grid.window_px) / grid.step_px + 1);
  const std::size_t n = static_cast<std::size_t>(nx_) * ny_;
  sum_w_.assign(n, 0);
  sum_u_.assign(n, 0);
  sum_v_.assign(n, 0);
  sum_vel_.assign(n, Eigen::Vector3d::Zero());
  count_.assign(n, 0);
}

void SurfaceTruth::Add(const PivPair& pair) {
  for (const PivPairParticle& p : pair.visible) {
    const Eigen::Vector2d mid = 0.5 * (p.pixel_a + p.pixel_b);
    // Window i covers [i step - 0.5, i step + window - 0.5) in pixel-centre coordinates.
    const int i = static_cast<int>(std::floor((mid.x() + 0.5) / grid_.step_px));
    const int j = static_cast<int>(std::floor((mid.y() + 0.5) / grid_.step_px));
    if (i < 0 || j < 0 || i >= nx_ || j >= ny_) continue;
    if (mid.x() + 0.5 - i * grid_.step_px >= grid_.window_px) continue;
    if (mid.y() + 0.5 - j * grid_.step_px >= grid_.window_px) continue;
    const std::size_t k = static_cast<std::size_t>(j) * nx_ + i;
    const double w = p.visible_pixels;
    const Eigen::Vector2d d = p.pixel_b - p.pixel_a;
    sum_w_[k] += w;
    sum_u_[k] += w * d.x();
    sum_v_[k] += w * d.y();
    sum_vel_[k] += w * p.velocity;
    ++count_[k];
  }
}

std::vector<SurfaceTruthNode> SurfaceTruth::Nodes() const {
  std::vector<SurfaceTruthNode> nodes;
  for (int j = 0; j < ny_; ++j) {
    for (int i = 0; i < nx_; ++i) {
      const std::size_t k = static_cast<std::size_t>(j) * nx_ + i;
      SurfaceTruthNode node;
      node.x_px = (grid_.window_px - 1) / 2.0 + i * grid_.step_px;
      node.y_px = (grid_.window_px - 1) / 2.0 + j * grid_.step_px;
      node.weight = sum_w_[k];
      node.beads = count_[k];
      if (sum_w_[k] > 0) {
        node.u_px = sum_u_[k] / sum_w_[k];
        node.v_px = sum_v_[k] / sum_w_[k];
        node.velocity = sum_vel_[k] / sum_w_[k];
      }
      nodes.push_back(node);
    }
  }
  return nodes;
}

}  // namespace chutelab::synth
