#include "chutelab/core/columns.h"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace chutelab {

ColumnGrid ColumnGrid::FromCentres(const std::vector<double>& x, const std::vector<double>& y,
                                   const std::vector<double>& z) {
  ColumnGrid g;
  g.nx = static_cast<int>(x.size());
  g.ny = static_cast<int>(y.size());
  g.nz = static_cast<int>(z.size());
  g.dx = x.size() > 1 ? x[1] - x[0] : 1;
  g.dy = y.size() > 1 ? y[1] - y[0] : 1;
  g.dz = z.size() > 1 ? z[1] - z[0] : 1;
  g.x0 = x.empty() ? 0 : x[0] - g.dx / 2;
  g.y0 = y.empty() ? 0 : y[0] - g.dy / 2;
  g.z0 = z.empty() ? 0 : z[0] - g.dz / 2;
  return g;
}

long ColumnGrid::ColumnOf(double x, double z) const {
  const double fx = std::floor((x - x0) / dx), fz = std::floor((z - z0) / dz);
  if (!(fx >= 0 && fx < nx && fz >= 0 && fz < nz)) return -1;
  return static_cast<long>(fz) * nx + static_cast<long>(fx);
}

void AddSphereSlices(double y, double r, double y0, double dy, int ny, double* column,
                     std::ptrdiff_t stride) {
  auto below = [r](double t) {  // volume of the sphere below centre + t (a spherical cap)
    t = std::clamp(t, -r, r);
    return std::numbers::pi * (r + t) * (r + t) * (2 * r - t) / 3;
  };
  // Clamped before the cast: a product may place a sphere at any finite height (or NaN).
  const double first = std::floor((y - r - y0) / dy), last = std::floor((y + r - y0) / dy);
  if (!(last >= 0 && first <= ny - 1)) return;
  const int lo = first > 0 ? static_cast<int>(first) : 0;
  const int hi = last < ny - 1 ? static_cast<int>(last) : ny - 1;
  for (int k = lo; k <= hi; ++k) {
    const double a = y0 + k * dy - y;
    column[k * stride] += below(a + dy) - below(a);
  }
}

void AddSolidVolume(const ColumnGrid& grid, const ColumnParticles& particles,
                    std::vector<double>* volume) {
  const std::size_t plane = static_cast<std::size_t>(grid.ny) * grid.nx;
  for (std::size_t i = 0; i < particles.radius.size(); ++i) {
    const long c = grid.ColumnOf(particles.x[i], particles.z[i]);
    if (c < 0) continue;
    const std::size_t iz = static_cast<std::size_t>(c) / grid.nx, ix = c % grid.nx;
    AddSphereSlices(particles.y[i], particles.radius[i], grid.y0, grid.dy, grid.ny,
                    volume->data() + iz * plane + ix, grid.nx);
  }
}

SurfaceLayer TopLayerVelocity(const ColumnGrid& grid, const ColumnParticles& particles,
                              double layer_thickness) {
  const std::size_t ncol = grid.columns(), n = particles.radius.size();
  std::vector<double> top(ncol, -1e30), count(ncol, 0);
  std::vector<long> column(n, -1);
  for (std::size_t i = 0; i < n; ++i) {
    column[i] = grid.ColumnOf(particles.x[i], particles.z[i]);
    if (column[i] >= 0) top[column[i]] = std::max(top[column[i]], particles.y[i]);
  }
  SurfaceLayer s;
  s.vz.assign(ncol, 0);
  s.vx.assign(ncol, 0);
  s.valid.assign(ncol, 0);
  for (std::size_t i = 0; i < n; ++i) {
    const long c = column[i];
    if (c < 0 || particles.y[i] < top[c] - layer_thickness) continue;
    s.vz[c] += particles.vz[i];
    s.vx[c] += particles.vx[i];
    count[c] += 1;
  }
  for (std::size_t c = 0; c < ncol; ++c) {
    if (count[c] == 0) continue;
    s.vz[c] /= count[c];
    s.vx[c] /= count[c];
    s.valid[c] = 1;
  }
  return s;
}

bool HalfMaximumHeight(const double* profile, int ny, std::ptrdiff_t stride, double y0, double dy,
                       double* height) {
  double peak = 0;
  for (int k = 0; k < ny; ++k) peak = std::max(peak, profile[k * stride]);
  if (peak <= 0) return false;
  const double half = 0.5 * peak;
  for (int k = ny; k-- > 0;) {
    const double f = profile[k * stride];
    if (f < half) continue;
    const double above = k + 1 < ny ? profile[(k + 1) * stride] : 0;
    *height = y0 + (k + 0.5 + (f - half) / (f - above)) * dy;
    return true;
  }
  return false;
}

ColumnHeights HalfMaximumHeights(const ColumnGrid& grid, const std::vector<double>& profile) {
  ColumnHeights h;
  h.height.assign(grid.columns(), 0);
  h.valid.assign(grid.columns(), 0);
  const std::size_t plane = static_cast<std::size_t>(grid.ny) * grid.nx;
  for (std::size_t iz = 0; iz < static_cast<std::size_t>(grid.nz); ++iz) {
    for (std::size_t ix = 0; ix < static_cast<std::size_t>(grid.nx); ++ix) {
      const std::size_t c = iz * grid.nx + ix;
      h.valid[c] = HalfMaximumHeight(profile.data() + iz * plane + ix, grid.ny, grid.nx, grid.y0,
                                     grid.dy, &h.height[c]);
    }
  }
  return h;
}

std::vector<std::size_t> BandColumns(std::span<const double> x, double centre, double width) {
  std::vector<std::size_t> columns;
  for (std::size_t j = 0; j < x.size(); ++j) {
    if (std::abs(x[j] - centre) <= width / 2 + 1e-12) columns.push_back(j);
  }
  if (!columns.empty() || x.empty()) return columns;
  double nearest = std::abs(x[0] - centre);
  for (double v : x) nearest = std::min(nearest, std::abs(v - centre));
  for (std::size_t j = 0; j < x.size(); ++j) {
    if (std::abs(x[j] - centre) <= nearest + 1e-12) columns.push_back(j);
  }
  return columns;
}

}  // namespace chutelab
