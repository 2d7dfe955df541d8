// Small synthetic products in the formats of docs/formats.md, from analytic fields, so that
// an exact comparison has zero differences and any perturbation is known.
#pragma once

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <string>
#include <vector>

#include "chutelab/compare/compare.h"
#include "chutelab/core/hdf5.h"
#include "chutelab/dem/run_file.h"
#include "chutelab/piv/io.h"
#include "chutelab/ptv/bed_height.h"

namespace chutelab::compare::testing {

// Surface velocity and bed height of a rate: streamwise growing along z, a spanwise bump that
// rises then falls along the chute and grows with the rate, a bed falling with the rate.
inline double Vz(double z, double x) { return (1 + 2 * z) * (1 - (x / 0.035) * (x / 0.035)); }
inline double Vx(double z, double x, double rpm) {
  return rpm / 16 * 0.2 * std::sin(std::numbers::pi * z / 0.25) * (1 - (x / 0.035) * (x / 0.035));
}
inline double Bed(double z, double rpm) { return 0.012 - 0.02 * z - 2e-4 * rpm; }

struct Perturbation {
  double dem_velocity_scale = 1;
  double dem_z_offset = 0;  // DEM coordinates = experiment coordinates + offset
  double dem_rpm = -1;      // rpm written into the DEM config (< 0: the true one)
  std::string piv_units = "px/pair";
  bool piv_empty = false;
  double piv_last_column_px = 0;  // > 0: the PIV grid's last column of nodes moved there
  double bed_bias_m = 0;          // added to the experiment's (PTV) bed height
  // The DEM's spanwise velocity times this factor from z = dem_spanwise_from_z_m on.
  double dem_spanwise_factor = 1;
  double dem_spanwise_from_z_m = 0;
  // > 0: the DEM's last column across the width saw the surface in this many of its 50 samples,
  // at 1 m/s spanwise (the dry edge of a bed).
  int dem_edge_samples = 0;
  // Snapshots inside the averaging window [0.2, 0.3] s whose velocities are the fields' times
  // 1 - 0.01, 1, 1 + 0.01, ... (their spread gives the DEM's temporal standard error).
  int window_snapshots = 0;
};

// PIV nodes every 16 px = 2.5 mm (6400 px/m), dt 1 ms; DEM cells 2.5 mm across, 5 mm along.
inline RunInputs WriteRate(const std::string& dir, double rpm, const Perturbation& p = {}) {
  std::filesystem::create_directories(dir);
  const std::string tag = std::to_string(static_cast<int>(rpm));
  RunInputs run;
  run.rpm = rpm;
  run.piv = dir + "/piv_" + tag + ".h5";
  run.piv_geometry = dir + "/geometry_" + tag + ".yaml";
  run.bed = dir + "/bed_" + tag + ".h5";
  run.dem = dir + "/dem_" + tag + ".h5";
  const double px_per_m = 6400, dt = 1e-3;
  {
    std::vector<double> xp, yp;
    for (int i = 0; i < 100; ++i) xp.push_back(8 + 16 * i);
    for (int j = 0; j < 28; ++j) yp.push_back(8 + 16 * j);
    // Through piv's writer: one pair, and the mean it is.
    piv::PivField field;
    field.nx = static_cast<int>(xp.size());
    field.ny = static_cast<int>(yp.size());
    field.x = xp;
    field.y = yp;
    piv::PivProduct product;
    piv::FieldAverage& mean = product.average;
    mean.nx = field.nx;
    mean.ny = field.ny;
    for (double y : yp) {
      for (double x : xp) {
        const double z = x / px_per_m + 0.00125, xc = y / px_per_m - 0.035;
        field.u.push_back(static_cast<float>(Vz(z, xc) * dt * px_per_m));
        field.v.push_back(static_cast<float>(Vx(z, xc, rpm) * dt * px_per_m));
        field.peak_ratio.push_back(2);
        field.flag.push_back(0);
        mean.std_u.push_back(0.1f);
        mean.std_v.push_back(0.1f);
        mean.count.push_back(p.piv_empty ? 0 : 10);
      }
    }
    if (p.piv_last_column_px > 0) field.x.back() = p.piv_last_column_px;
    mean.mean_u = field.u;
    mean.mean_v = field.v;
    product.pairs = {field};
    product.pair_names = {"a.png b.png"};
    product.units = {px_per_m, dt};
    piv::WritePivH5(run.piv, product, {"piv_field", "piv: {}\n", {}});
    if (p.piv_units != "px/pair") {
      H5File::OpenReadWrite(run.piv).SetAttribute("u", "units", p.piv_units);
    }
    std::ofstream g(run.piv_geometry);
    g << "px_per_m: 6400\ndt_s: 0.001\nimage_to_chute:\n  z: [" << 1 / px_per_m << ", 0, 0.00125]\n"
      << "  x: [0, " << 1 / px_per_m << ", -0.035]\n";
  }
  std::vector<double> xs, zs;
  for (int i = 0; i < 28; ++i) xs.push_back(-0.03375 + 0.0025 * i);
  for (int k = 0; k < 50; ++k) zs.push_back(0.0025 + 0.005 * k);
  {
    std::vector<double> h, ys;
    std::vector<std::uint8_t> valid;
    for (double z : zs) {
      for (std::size_t i = 0; i < xs.size(); ++i) {
        h.push_back(Bed(z, rpm) + p.bed_bias_m);
        valid.push_back(1);
      }
    }
    for (int k = 0; k < 100; ++k) ys.push_back(0.00025 + 0.0005 * k);
    // Through ptv's writer (no tracks: the density grid is empty).
    ptv::BedHeightMap map;
    map.z = zs;
    map.x = xs;
    map.y = ys;
    map.height = map.raw_height = h;
    map.valid = valid;
    map.density.assign(zs.size() * xs.size() * ys.size(), 0);
    map.profile.assign(zs.size(), 0);
    map.profile_valid.assign(zs.size(), 0);
    ptv::WriteBedHeight(map, run.bed, "", {"bed_height", "bedheight: {}\n", {}});
  }
  {
    // Through dem's writer; no *_std, so the comparison falls back to the snapshots' spread.
    dem::RunFields f;
    const auto DemSpanwise = [&](double z) {
      return z >= p.dem_spanwise_from_z_m ? p.dem_spanwise_factor : 1.0;
    };
    f.x = xs;
    for (double z : zs) f.z.push_back(z + p.dem_z_offset);
    for (int k = 0; k < 20; ++k) f.y.push_back(0.000875 + 0.00175 * k);
    for (double z : zs) {
      for (double x : xs) {
        f.surface_velocity_z.push_back(p.dem_velocity_scale * Vz(z, x));
        const bool edge = p.dem_edge_samples > 0 && x == xs.back();
        f.surface_velocity_x.push_back(
            edge ? 1.0 : p.dem_velocity_scale * DemSpanwise(z) * Vx(z, x, rpm));
        f.surface_samples.push_back(edge ? p.dem_edge_samples : 50);
        f.bed_height.push_back(Bed(z, rpm));
        f.bed_height_valid.push_back(1);
      }
    }
    f.samples = 50;
    f.average_from = 0.2;
    f.average_to = 0.3;
    H5File file = H5File::Create(run.dem);
    const double dem_rpm = p.dem_rpm >= 0 ? p.dem_rpm : rpm;
    WriteProvenance(
        file, {"dem_run",
               "dem:\n  rpm: " + std::to_string(dem_rpm) + "\n  chute: {radius: 0.035, z_axis: " +
                   std::to_string(-0.035 + p.dem_z_offset) + "}\n",
               {}});
    dem::WriteRunFields(file, f);
    // Snapshots: a particle per cell on the surface; the last one at t = 0.3 s (fig 2).
    const int count = std::max(1, p.window_snapshots);
    for (int k = 0; k < count; ++k) {
      const double factor = p.window_snapshots > 0 ? 1 + 0.01 * (k - (count - 1) / 2.0) : 1;
      dem::Snapshot snap;
      snap.time_s = count == 1 ? 0.3 : 0.22 + 0.08 * k / (count - 1);
      for (double z : f.z) {
        for (double x : xs) {
          const double ze = z - p.dem_z_offset;
          snap.position.insert(snap.position.end(), {x, Bed(ze, rpm), z});
          snap.velocity.insert(snap.velocity.end(),
                               {factor * p.dem_velocity_scale * DemSpanwise(ze) * Vx(ze, x, rpm), 0,
                                factor * p.dem_velocity_scale * Vz(ze, x)});
          snap.omega.insert(snap.omega.end(), {0, 0, 0});
          snap.radius.push_back(1.5e-3);
          snap.id.push_back(static_cast<std::int64_t>(snap.id.size()) + 1);
        }
      }
      dem::WriteSnapshot(file, "00000" + std::to_string(k), snap);
    }
  }
  return run;
}

// Stations on nodes of both grids, inside the 0.25 m of the products.
inline CompareOptions Options(std::vector<RunInputs> runs) {
  CompareOptions o;
  o.runs = std::move(runs);
  o.stations_m = {0.0525, 0.1025, 0.1525, 0.2025};
  o.experiment_axis_z_m = -0.035;
  o.config_source = "test.yaml";
  return o;
}

}  // namespace chutelab::compare::testing
