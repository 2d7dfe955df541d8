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
    std::vector<float> u, v, su, sv;
    std::vector<std::int32_t> count;
    for (double y : yp) {
      for (double x : xp) {
        const double z = x / px_per_m + 0.00125, xc = y / px_per_m - 0.035;
        u.push_back(static_cast<float>(Vz(z, xc) * dt * px_per_m));
        v.push_back(static_cast<float>(Vx(z, xc, rpm) * dt * px_per_m));
        su.push_back(0.1f);
        sv.push_back(0.1f);
        count.push_back(p.piv_empty ? 0 : 10);
      }
    }
    H5File f = H5File::Create(run.piv);
    WriteProvenance(f, {"piv_field", "piv: {}\n", {}});
    f.Write("x", xp);
    f.Write("y", yp);
    const std::vector<std::uint64_t> shape{yp.size(), xp.size()};
    f.Write("mean/u", u, shape);
    f.Write("mean/v", v, shape);
    f.Write("std/u", su, shape);
    f.Write("std/v", sv, shape);
    f.Write("count", count, shape);
    f.Write("u", u, {1, yp.size(), xp.size()});
    f.SetAttribute("u", "units", p.piv_units);
    f.SetAttribute("x", "units", "px");
    f.SetAttribute("/", "dt", dt);
    f.SetAttribute("/", "px_per_m", px_per_m);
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
        h.push_back(Bed(z, rpm));
        valid.push_back(1);
      }
    }
    for (int k = 0; k < 100; ++k) ys.push_back(0.00025 + 0.0005 * k);
    H5File f = H5File::Create(run.bed);
    WriteProvenance(f, {"bed_height", "bedheight: {}\n", {}});
    f.Write("z", zs);
    f.Write("x", xs);
    f.Write("y", ys);
    f.Write("height", h, {zs.size(), xs.size()});
    f.Write("valid", valid, {zs.size(), xs.size()});
  }
  {
    // Through dem's writer; no *_std, so the comparison falls back to the snapshots' spread.
    dem::RunFields f;
    f.x = xs;
    for (double z : zs) f.z.push_back(z + p.dem_z_offset);
    for (int k = 0; k < 20; ++k) f.y.push_back(0.000875 + 0.00175 * k);
    for (double z : zs) {
      for (double x : xs) {
        f.surface_velocity_z.push_back(p.dem_velocity_scale * Vz(z, x));
        f.surface_velocity_x.push_back(p.dem_velocity_scale * Vx(z, x, rpm));
        f.surface_samples.push_back(50);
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
          snap.velocity.insert(snap.velocity.end(), {factor * p.dem_velocity_scale * Vx(ze, x, rpm),
                                                     0, factor * p.dem_velocity_scale * Vz(ze, x)});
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
