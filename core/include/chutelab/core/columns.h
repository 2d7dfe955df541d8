// Column coarse-graining of spheres in the chute frame: the definitions the validation compares,
// shared by the DEM's averaged fields, the PTV bed height and the comparison.
//
// A grid of cells covers the chute: x across, y up (normal to the axis), z along. A column is
// the stack of cells over one (z, x) cell; a particle belongs to the column of its centre.
//
// - Solid volume: each sphere's volume is shared among the y cells of its column by exact slice
//   volumes (spherical caps), so a profile is not broken up by cells thinner than a particle.
//   Solid fraction = volume / cell volume (averaged over samples by the caller).
// - Surface velocity: the mean velocity of the column's top layer, the particles whose centre
//   lies within one layer thickness (a particle diameter) below the column's highest centre.
// - Bed height: scanning the column's solid-volume profile from the top, where it first reaches
//   half of its maximum, linear between cell centres (the upper edge of the bed, free of the
//   half-cell bias of a partly filled top cell).
//
//   ColumnGrid grid = ColumnGrid::FromCentres(xs, ys, zs);
//   std::vector<double> volume(grid.cells(), 0.0);
//   AddSolidVolume(grid, particles, &volume);
//   const ColumnHeights bed = HalfMaximumHeights(grid, volume);
//   const SurfaceLayer surface = TopLayerVelocity(grid, particles, diameter);
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

namespace chutelab {

// Uniform cells from a lower corner (m); cells are indexed [z][y][x], columns [z][x].
struct ColumnGrid {
  int nx = 0, ny = 0, nz = 0;
  double x0 = 0, y0 = 0, z0 = 0;  // lower corner, m
  double dx = 1, dy = 1, dz = 1;  // cell size, m

  // From uniform, increasing cell centres (a product's `x`, `y`, `z`; one centre: size 1).
  static ColumnGrid FromCentres(const std::vector<double>& x, const std::vector<double>& y,
                                const std::vector<double>& z);
  std::size_t columns() const { return static_cast<std::size_t>(nx) * nz; }
  std::size_t cells() const { return columns() * ny; }
  // iz * nx + ix of the column holding (x, z); -1 outside the grid.
  long ColumnOf(double x, double z) const;
};

// Particles as parallel arrays (m, m/s), as the DEM engine keeps them.
struct ColumnParticles {
  std::span<const double> x, y, z, vx, vz, radius;
};

// Adds the volume of a sphere (centre height y, radius r) to the `ny` cells of one column
// starting at y0 with height dy, slice by slice; cell k is column[k * stride] (m^3).
void AddSphereSlices(double y, double r, double y0, double dy, int ny, double* column,
                     std::ptrdiff_t stride);

// Adds every particle's sphere to the cells of its column: `volume` [z][y][x], m^3.
void AddSolidVolume(const ColumnGrid& grid, const ColumnParticles& particles,
                    std::vector<double>* volume);

// Mean velocity of each column's top layer; valid = 0 (and 0 m/s) where no particle is.
struct SurfaceLayer {
  std::vector<double> vz, vx;  // [z][x], m/s
  std::vector<std::uint8_t> valid;
};
SurfaceLayer TopLayerVelocity(const ColumnGrid& grid, const ColumnParticles& particles,
                              double layer_thickness);

// The half-maximum height of one column profile (cell k at profile[k * stride], bottom first):
// y0 + (k + 0.5 + f) dy for the crossing between the centres of cells k and k + 1 (above the
// top cell the profile is taken as 0). False where the profile holds nothing.
bool HalfMaximumHeight(const double* profile, int ny, std::ptrdiff_t stride, double y0, double dy,
                       double* height);

// HalfMaximumHeight of every column of a [z][y][x] profile (volume or solid fraction).
struct ColumnHeights {
  std::vector<double> height;  // [z][x], m; 0 where not valid
  std::vector<std::uint8_t> valid;
};
ColumnHeights HalfMaximumHeights(const ColumnGrid& grid, const std::vector<double>& profile);

// The columns of a width band: indices of the column centres `x` within width / 2 of `centre`
// (the nearest columns, ties included, if none is), the one rule of a band for the bed-height
// product's profile, the comparison and the scores.
std::vector<std::size_t> BandColumns(std::span<const double> x, double centre, double width);

}  // namespace chutelab
