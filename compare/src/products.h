// Internal: the three products read into grids the comparison samples.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "chutelab/compare/compare.h"

namespace chutelab::compare::internal {

// Values on a rectangular grid of node coordinates (rows along a0, columns along a1), with a
// validity mask; bilinear sampling needs every corner of non-zero weight valid.
struct Grid2 {
  std::vector<double> a0, a1;
  std::vector<double> value;  // [a0][a1]
  std::vector<std::uint8_t> valid;
  bool Sample(double t0, double t1, double* out) const;
};

// A profile along one coordinate (linear sampling between valid nodes).
struct Profile1 {
  std::vector<double> a, value, se;
  std::vector<std::uint8_t> valid;
  bool Sample(double t, double* out, double* out_se) const;
  double Min() const;  // of the valid nodes' coordinates
  double Max() const;
};

// Columns of `values` [z][x] whose centres lie in the band (the nearest one if none does),
// averaged per z row over the valid ones.
Profile1 BandProfile(const std::vector<double>& z, const std::vector<double>& x,
                     const std::vector<double>& values, const std::vector<double>& se,
                     const std::vector<std::uint8_t>& valid, double centre, double width);

struct PivProduct {
  std::string path;
  Grid2 u, v, se_u, se_v;  // px per pair, rows y_px, columns x_px
  double dt_s = 0, px_per_m = 0;
  PivAlignment alignment;                 // resolved: coefficients, scale and dt
  std::array<double, 4> px_from_chute{};  // inverse of the linear part, (z, x) -> (x_px, y_px)
  double z_min = 0, z_max = 0, x_min = 0, x_max = 0;  // chute box of the nodes
  std::string uncertainty;
  // Chute-frame surface velocity (m/s) and standard errors at chute (z, x).
  bool Sample(double z, double x, double* vz, double* vx, double* se_vz, double* se_vx) const;
};
PivProduct ReadPiv(const RunInputs& run, const std::string& yaml_source, std::size_t run_index);

struct BedProduct {
  std::string path;
  std::vector<double> z, x, height;  // [z][x]
  std::vector<std::uint8_t> valid;
  double se_m = 0;  // y cell / sqrt(12): the resolution of the track-density grid
};
BedProduct ReadBed(const RunInputs& run, const std::string& yaml_source, std::size_t run_index);

struct DemProduct {
  std::string path;
  double rpm = 0, z_axis_m = 0, radius_m = 0;
  std::vector<double> z, x;    // cell centres
  Grid2 vz, vx, se_vz, se_vx;  // rows z, columns x
  std::vector<double> bed, bed_se;
  std::vector<std::uint8_t> bed_valid;
  std::string uncertainty;
  std::string last_snapshot;
  double last_snapshot_time = 0;
};
DemProduct ReadDem(const RunInputs& run, const std::string& yaml_source, std::size_t run_index);

}  // namespace chutelab::compare::internal
