#include "chutelab/dem/field_average.h"

#include <algorithm>
#include <cmath>

namespace chutelab::dem {

FieldAverager::FieldAverager(const SceneOptions& scene) : layer_(scene.particle_diameter) {
  const double R = scene.chute.radius;
  grid_.nx = scene.fields.nx;
  grid_.ny = scene.fields.ny;
  grid_.nz = scene.fields.nz;
  grid_.x0 = -R;
  grid_.y0 = 0;
  grid_.z0 = scene.chute.z_start;
  grid_.dx = 2 * R / grid_.nx;
  grid_.dy = R / grid_.ny;
  grid_.dz = (scene.chute.z_outlet - scene.chute.z_start) / grid_.nz;
  for (auto* v : {&volume_, &mass_, &mvx_, &mvy_, &mvz_, &sample_volume_}) {
    v->assign(grid_.cells(), 0);
  }
  for (auto* v : {&surf_vz_, &surf_vx_, &surf_vz2_, &surf_vx2_, &surf_count_, &bed_sum_, &bed_sum2_,
                  &bed_count_}) {
    v->assign(grid_.columns(), 0);
  }
}

void FieldAverager::Add(const ParticleArrays& state) {
  const ColumnGrid& g = grid_;
  const ColumnParticles particles{state.x, state.y, state.z, state.vx, state.vz, state.radius};
  // The running volume gets each particle directly (not a sample's sum), so the averaged solid
  // fraction does not depend on how samples are grouped.
  AddSolidVolume(g, particles, &volume_);
  // Mass and momentum go to the centre's cell.
  const auto& y = state.y;
  const auto& m = state.mass;
  for (std::size_t i = 0; i < state.size(); ++i) {
    const long c = g.ColumnOf(state.x[i], state.z[i]);
    const int iy = static_cast<int>(std::floor((y[i] - g.y0) / g.dy));
    if (c < 0 || iy < 0 || iy >= g.ny) continue;
    const std::size_t cell = (c / g.nx * g.ny + iy) * g.nx + c % g.nx;
    mass_[cell] += m[i];
    mvx_[cell] += m[i] * state.vx[i];
    mvy_[cell] += m[i] * state.vy[i];
    mvz_[cell] += m[i] * state.vz[i];
  }
  const SurfaceLayer surface = TopLayerVelocity(g, particles, layer_);
  for (std::size_t c = 0; c < g.columns(); ++c) {
    if (!surface.valid[c]) continue;
    surf_vz_[c] += surface.vz[c];
    surf_vx_[c] += surface.vx[c];
    surf_vz2_[c] += surface.vz[c] * surface.vz[c];
    surf_vx2_[c] += surface.vx[c] * surface.vx[c];
    surf_count_[c] += 1;
  }
  // This sample's bed height, for the temporal spread (fields/bed_height_std).
  std::fill(sample_volume_.begin(), sample_volume_.end(), 0.0);
  AddSolidVolume(g, particles, &sample_volume_);
  const ColumnHeights bed = HalfMaximumHeights(g, sample_volume_);
  for (std::size_t c = 0; c < g.columns(); ++c) {
    if (!bed.valid[c]) continue;
    bed_sum_[c] += bed.height[c];
    bed_sum2_[c] += bed.height[c] * bed.height[c];
    bed_count_[c] += 1;
  }
  ++samples_;
}

RunFields FieldAverager::Fields(double average_from, double average_to) const {
  const ColumnGrid& g = grid_;
  const std::size_t ncell = g.cells(), ncol = g.columns();
  const double cell_volume = g.dx * g.dy * g.dz;
  RunFields f;
  for (auto* v : {&f.solid_fraction, &f.velocity_x, &f.velocity_y, &f.velocity_z}) {
    v->assign(ncell, 0);
  }
  for (std::size_t c = 0; c < ncell; ++c) {
    if (samples_ > 0) f.solid_fraction[c] = volume_[c] / (cell_volume * samples_);
    if (mass_[c] > 0) {
      f.velocity_x[c] = mvx_[c] / mass_[c];
      f.velocity_y[c] = mvy_[c] / mass_[c];
      f.velocity_z[c] = mvz_[c] / mass_[c];
    }
  }
  // Sample standard deviation over the samples (n - 1); 0 with fewer than two.
  auto spread = [](double sum, double sum2, double n) {
    if (n <= 1) return 0.0;
    const double mean = sum / n;
    return std::sqrt(std::max(0.0, (sum2 - n * mean * mean) / (n - 1)));
  };
  for (auto* v : {&f.surface_velocity_z, &f.surface_velocity_x, &f.surface_velocity_z_std,
                  &f.surface_velocity_x_std, &f.bed_height_std}) {
    v->assign(ncol, 0);
  }
  for (std::size_t c = 0; c < ncol; ++c) {
    const double n = surf_count_[c];
    f.surface_velocity_z[c] = n > 0 ? surf_vz_[c] / n : 0;
    f.surface_velocity_x[c] = n > 0 ? surf_vx_[c] / n : 0;
    f.surface_velocity_z_std[c] = spread(surf_vz_[c], surf_vz2_[c], n);
    f.surface_velocity_x_std[c] = spread(surf_vx_[c], surf_vx2_[c], n);
    f.bed_height_std[c] = spread(bed_sum_[c], bed_sum2_[c], bed_count_[c]);
  }
  f.surface_samples = surf_count_;
  f.bed_height_samples = bed_count_;
  // Bed height of the averaged solid fraction.
  ColumnHeights bed = HalfMaximumHeights(g, f.solid_fraction);
  f.bed_height = std::move(bed.height);
  f.bed_height_valid = std::move(bed.valid);
  for (int k = 0; k < g.nx; ++k) f.x.push_back(g.x0 + (k + 0.5) * g.dx);
  for (int k = 0; k < g.ny; ++k) f.y.push_back(g.y0 + (k + 0.5) * g.dy);
  for (int k = 0; k < g.nz; ++k) f.z.push_back(g.z0 + (k + 0.5) * g.dz);
  f.samples = samples_;
  f.average_from = average_from;
  f.average_to = average_to;
  return f;
}

Snapshot SnapshotOf(const ParticleArrays& state, double time_s) {
  Snapshot s;
  s.time_s = time_s;
  const std::size_t n = state.size();
  s.position.resize(3 * n);
  s.velocity.resize(3 * n);
  s.omega.resize(3 * n);
  for (std::size_t i = 0; i < n; ++i) {
    const double p[3] = {state.x[i], state.y[i], state.z[i]};
    const double v[3] = {state.vx[i], state.vy[i], state.vz[i]};
    const double w[3] = {state.wx[i], state.wy[i], state.wz[i]};
    for (int k = 0; k < 3; ++k) {
      s.position[3 * i + k] = p[k];
      s.velocity[3 * i + k] = v[k];
      s.omega[3 * i + k] = w[k];
    }
  }
  s.radius = state.radius;
  s.id = state.id;
  return s;
}

}  // namespace chutelab::dem
