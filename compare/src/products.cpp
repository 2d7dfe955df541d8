// The three products read through their modules' readers (piv::ReadField, ptv::ReadBedHeight,
// dem::ReadRun*) into grids the comparison samples, with the checks that tie them to the
// comparison's configuration (rate, alignment).
#include "products.h"

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <numbers>

#include "chutelab/core/columns.h"
#include "chutelab/core/config.h"
#include "chutelab/core/error.h"
#include "chutelab/core/hdf5.h"
#include "chutelab/core/product_checks.h"
#include "chutelab/dem/run_file.h"
#include "chutelab/piv/field_file.h"
#include "chutelab/ptv/bed_height.h"
#include "chutelab/synth/piv_geometry.h"

namespace chutelab::compare::internal {

namespace {

// The least share of a DEM run's samples in which a column must have seen the surface.
constexpr double kLeastSurfaceShare = 0.1;

// Index i and fraction f with a[i] + f (a[i+1] - a[i]) = t; false outside [a0, a_{n-1}].
bool Locate(const std::vector<double>& a, double t, std::size_t* i, double* f) {
  const std::size_t n = a.size();
  if (n == 0 || !std::isfinite(t)) return false;
  const double eps = 1e-9 * std::max(1.0, n > 1 ? std::abs(a[n - 1] - a[0]) : 1.0);
  if (n == 1) {
    if (std::abs(t - a[0]) > eps) return false;
    *i = 0;
    *f = 0;
    return true;
  }
  if (t < a[0] - eps || t > a[n - 1] + eps) return false;
  std::size_t k = static_cast<std::size_t>(std::upper_bound(a.begin(), a.end(), t) - a.begin());
  k = std::clamp<std::size_t>(k, 1, n - 1);
  *i = k - 1;
  *f = std::clamp((t - a[k - 1]) / (a[k] - a[k - 1]), 0.0, 1.0);
  return true;
}

H5File OpenProduct(const std::string& path, const std::string& role, const std::string& kind,
                   const std::string& yaml_source, std::size_t run_index) {
  if (path.empty()) {
    throw InputError(fmt::format("{}: compare.runs[{}].{} is missing (the {} product)", yaml_source,
                                 run_index, role, kind));
  }
  if (!std::filesystem::exists(path)) {
    throw InputError(fmt::format("{}: file not found (compare.runs[{}].{} in {})", path, run_index,
                                 role, yaml_source));
  }
  H5File file = [&] {
    try {
      return H5File::OpenReadOnly(path);
    } catch (const std::exception& e) {
      throw InputError(path + ": not an HDF5 file (" + e.what() + ")");
    }
  }();
  if (file.HasAttribute("/", "kind")) {
    const std::string k = file.GetStringAttribute("/", "kind");
    if (k != kind) {
      throw InputError(fmt::format("{}: a {} product, expected {} (compare.runs[{}].{})", path, k,
                                   kind, run_index, role));
    }
  }
  return file;
}

// A number from a YAML text (a geometry file, a product's config attribute), finite.
void CheckRpm(double stated, double wanted, const std::string& where, const std::string& path,
              const std::string& yaml_source, std::size_t run_index) {
  if (std::abs(stated - wanted) > 1e-6 * std::max(1.0, std::abs(wanted))) {
    throw InputError(
        fmt::format("{}: rotation rate {} rpm ({}) differs from compare.runs[{}].rpm = {} in {}",
                    path, stated, where, run_index, wanted, yaml_source));
  }
}

}  // namespace

bool Grid2::Sample(double t0, double t1, double* out) const {
  std::size_t i = 0, j = 0;
  double f = 0, g = 0;
  if (!Locate(a0, t0, &i, &f) || !Locate(a1, t1, &j, &g)) return false;
  const std::size_t n1 = a1.size();
  double sum = 0;
  for (int di = 0; di < 2; ++di) {
    for (int dj = 0; dj < 2; ++dj) {
      const double w = (di ? f : 1 - f) * (dj ? g : 1 - g);
      if (w == 0) continue;
      const std::size_t c = (i + di) * n1 + (j + dj);
      if (!valid[c]) return false;
      sum += w * value[c];
    }
  }
  *out = sum;
  return true;
}

bool Profile1::Sample(double t, double* out, double* out_se) const {
  std::size_t i = 0;
  double f = 0;
  if (!Locate(a, t, &i, &f)) return false;
  double v = 0, s = 0;
  for (int d = 0; d < 2; ++d) {
    const double w = d ? f : 1 - f;
    if (w == 0) continue;
    if (!valid[i + d]) return false;
    v += w * value[i + d];
    s += w * se[i + d];
  }
  *out = v;
  *out_se = s;
  return true;
}

double Profile1::Min() const {
  for (std::size_t k = 0; k < a.size(); ++k) {
    if (valid[k]) return a[k];
  }
  return 0;
}

double Profile1::Max() const {
  for (std::size_t k = a.size(); k-- > 0;) {
    if (valid[k]) return a[k];
  }
  return 0;
}

Profile1 BandProfile(const std::vector<double>& z, const std::vector<double>& x,
                     const std::vector<double>& values, const std::vector<double>& se,
                     const std::vector<std::uint8_t>& valid, double centre, double width) {
  const std::vector<std::size_t> columns = BandColumns(x, centre, width);
  Profile1 p;
  p.a = z;
  p.value.assign(z.size(), 0);
  p.se.assign(z.size(), 0);
  p.valid.assign(z.size(), 0);
  for (std::size_t i = 0; i < z.size(); ++i) {
    double sum = 0, var = 0;
    int n = 0;
    for (std::size_t j : columns) {
      const std::size_t c = i * x.size() + j;
      if (!valid[c] || !std::isfinite(values[c])) continue;
      sum += values[c];
      var += se[c] * se[c];
      ++n;
    }
    if (n == 0) continue;
    p.value[i] = sum / n;
    p.se[i] = std::sqrt(var) / n;
    p.valid[i] = 1;
  }
  return p;
}

bool PivProduct::Sample(double z, double x, double* vz, double* vx, double* se_vz,
                        double* se_vx) const {
  const auto& az = alignment.z_from_px;
  const auto& ax = alignment.x_from_px;
  const double dz = z - az[2], dx = x - ax[2];
  const double xp = px_from_chute[0] * dz + px_from_chute[1] * dx;
  const double yp = px_from_chute[2] * dz + px_from_chute[3] * dx;
  double pu = 0, pv = 0, su = 0, sv = 0;
  if (!u.Sample(yp, xp, &pu) || !v.Sample(yp, xp, &pv) || !se_u.Sample(yp, xp, &su) ||
      !se_v.Sample(yp, xp, &sv)) {
    return false;
  }
  // Displacement (px per pair) to chute velocity through the linear part of the alignment.
  *vz = (az[0] * pu + az[1] * pv) / dt_s;
  *vx = (ax[0] * pu + ax[1] * pv) / dt_s;
  *se_vz = std::hypot(az[0] * su, az[1] * sv) / dt_s;
  *se_vx = std::hypot(ax[0] * su, ax[1] * sv) / dt_s;
  return true;
}

PivProduct ReadPiv(const RunInputs& run, const std::string& yaml_source, std::size_t run_index) {
  PivProduct p;
  p.path = run.piv;
  const H5File file = OpenProduct(run.piv, "piv", "piv_field", yaml_source, run_index);
  const piv::FieldFile field = piv::ReadField(file);
  const std::vector<double>&x = field.x, &y = field.y;
  std::vector<std::uint8_t> valid(field.count.size());
  std::size_t n_single = 0;
  std::vector<double> se_u(field.count.size(), 0), se_v(field.count.size(), 0);
  for (std::size_t k = 0; k < field.count.size(); ++k) {
    valid[k] = field.count[k] > 0;
    n_single += field.count[k] == 1;
    if (field.count[k] > 1) {
      se_u[k] = field.std_u[k] / std::sqrt(static_cast<double>(field.count[k]));
      se_v[k] = field.std_v[k] / std::sqrt(static_cast<double>(field.count[k]));
    }
  }
  p.uncertainty = field.ensemble ? "PIV ensemble correlation: no standard error (0)"
                                 : "PIV standard error std/sqrt(count)";
  if (!field.ensemble && n_single > 0) {
    p.uncertainty += fmt::format(" (0 at {} nodes with a single sample)", n_single);
  }
  p.u = {y, x, field.mean_u, valid};
  p.v = {y, x, field.mean_v, valid};
  p.se_u = {y, x, se_u, valid};
  p.se_v = {y, x, se_v, valid};
  const double file_dt = field.dt_s, file_scale = field.px_per_m;
  if (field.rpm) CheckRpm(*field.rpm, run.rpm, "attribute rpm", p.path, yaml_source, run_index);

  // The alignment: a geometry file, or scale + origin from the YAML.
  PivAlignment al = run.alignment;
  if (!run.piv_geometry.empty()) {
    if (!std::filesystem::exists(run.piv_geometry)) {
      throw InputError(fmt::format("{}: file not found (compare.runs[{}].piv_geometry in {})",
                                   run.piv_geometry, run_index, yaml_source));
    }
    const synth::PivGeometry g = synth::ReadPivGeometry(run.piv_geometry);
    al.z_from_px = g.z_from_px;
    al.x_from_px = g.x_from_px;
    al.px_per_m = g.px_per_m;
    al.dt_s = g.dt_s;
    al.rpm = g.rpm;
    al.source = run.piv_geometry;
    al.given = true;
    if (al.rpm >= 0) CheckRpm(al.rpm, run.rpm, "key rpm", run.piv_geometry, yaml_source, run_index);
  }
  if (!al.given) {
    throw InputError(fmt::format(
        "{}: compare.runs[{}] needs piv_geometry (a geometry YAML) or piv_alignment (px_per_m, "
        "origin) to place {} in the chute frame",
        yaml_source, run_index, p.path));
  }
  const double det = al.z_from_px[0] * al.x_from_px[1] - al.z_from_px[1] * al.x_from_px[0];
  if (!(std::abs(det) > 0) || !std::isfinite(det)) {
    throw InputError(al.source +
                     ": chute_from_image is singular (z and x along the same image axis)");
  }
  const double scale_of_map = 1 / std::sqrt(std::abs(det));  // px per m
  if (al.px_per_m > 0 && std::abs(al.px_per_m - scale_of_map) > 1e-3 * al.px_per_m) {
    throw InputError(fmt::format("{}: px_per_m = {} but chute_from_image scales {} px per m",
                                 al.source, al.px_per_m, scale_of_map));
  }
  if (file_scale > 0 && std::abs(file_scale - scale_of_map) > 1e-3 * file_scale) {
    throw InputError(fmt::format("{}: px_per_m = {} differs from the alignment's {} ({})", p.path,
                                 file_scale, scale_of_map, al.source));
  }
  if (file_dt > 0 && al.dt_s > 0 && std::abs(file_dt - al.dt_s) > 1e-9 * file_dt) {
    throw InputError(fmt::format("{}: dt = {} s differs from dt_s = {} s of {}", p.path, file_dt,
                                 al.dt_s, al.source));
  }
  p.dt_s = file_dt > 0 ? file_dt : al.dt_s;
  if (!(p.dt_s > 0)) {
    throw InputError(p.path + ": the time between images is unknown (attribute dt is 0 and " +
                     al.source + " gives no dt_s)");
  }
  p.px_per_m = scale_of_map;
  al.px_per_m = scale_of_map;
  al.dt_s = p.dt_s;
  p.alignment = al;
  // (z, x) - offsets = A (x_px, y_px); px = A^-1 (...).
  p.px_from_chute = {al.x_from_px[1] / det, -al.z_from_px[1] / det, -al.x_from_px[0] / det,
                     al.z_from_px[0] / det};
  p.z_min = p.x_min = std::numeric_limits<double>::infinity();
  p.z_max = p.x_max = -std::numeric_limits<double>::infinity();
  for (double xp : {x.front(), x.back()}) {
    for (double yp : {y.front(), y.back()}) {
      const double zc = al.z_from_px[0] * xp + al.z_from_px[1] * yp + al.z_from_px[2];
      const double xc = al.x_from_px[0] * xp + al.x_from_px[1] * yp + al.x_from_px[2];
      p.z_min = std::min(p.z_min, zc);
      p.z_max = std::max(p.z_max, zc);
      p.x_min = std::min(p.x_min, xc);
      p.x_max = std::max(p.x_max, xc);
    }
  }
  return p;
}

BedProduct ReadBed(const RunInputs& run, const std::string& yaml_source, std::size_t run_index) {
  BedProduct b;
  b.path = run.bed;
  const H5File file = OpenProduct(run.bed, "bed", "bed_height", yaml_source, run_index);
  ptv::BedHeightMap map = ptv::ReadBedHeight(file);
  b.z = std::move(map.z);
  b.x = std::move(map.x);
  b.height = std::move(map.height);
  b.valid = std::move(map.valid);
  if (map.y.size() > 1) b.se_m = (map.y[1] - map.y[0]) / std::sqrt(12.0);
  if (file.HasAttribute("/", "rpm")) {
    CheckRpm(file.GetDoubleAttribute("/", "rpm"), run.rpm, "attribute rpm", b.path, yaml_source,
             run_index);
  }
  return b;
}

namespace {

// Per-snapshot surface velocity and bed height of each (z, x) column, by the definitions the
// run file's averages use (core/columns.h), the layer one (largest) diameter thick.
struct SnapshotColumns {
  SurfaceLayer surface;
  ColumnHeights bed;
};

SnapshotColumns ColumnsOf(const dem::Snapshot& snap, const std::vector<double>& xs,
                          const std::vector<double>& ys, const std::vector<double>& zs) {
  const std::size_t n = snap.size();
  std::vector<double> x(n), y(n), z(n), vx(n), vz(n);
  double d = 0;
  for (std::size_t i = 0; i < n; ++i) {
    x[i] = snap.position[3 * i];
    y[i] = snap.position[3 * i + 1];
    z[i] = snap.position[3 * i + 2];
    vx[i] = snap.velocity[3 * i];
    vz[i] = snap.velocity[3 * i + 2];
    d = std::max(d, 2 * snap.radius[i]);
  }
  const ColumnGrid grid = ColumnGrid::FromCentres(xs, ys, zs);
  const ColumnParticles particles{x, y, z, vx, vz, snap.radius};
  std::vector<double> volume(grid.cells(), 0.0);
  AddSolidVolume(grid, particles, &volume);
  return {TopLayerVelocity(grid, particles, d), HalfMaximumHeights(grid, volume)};
}

}  // namespace

DemProduct ReadDem(const RunInputs& run, const std::string& yaml_source, std::size_t run_index) {
  DemProduct p;
  p.path = run.dem;
  const H5File file = OpenProduct(run.dem, "dem", "dem_run", yaml_source, run_index);
  const dem::RunInfo info = dem::ReadRunInfo(file);
  if (info.config_yaml.empty()) {
    throw InputError(p.path + ": no config attribute: its rotation rate and axis are unknown");
  }
  if (!info.scene_known) {
    throw InputError(p.path + ": the config attribute lacks dem.rpm or dem.chute.z_axis");
  }
  p.rpm = info.rpm;
  p.z_axis_m = info.z_axis_m;
  p.radius_m = info.radius_m;
  CheckRpm(p.rpm, run.rpm, "dem.rpm in its config", p.path, yaml_source, run_index);
  const dem::RunFields f = dem::ReadRunFields(file);
  p.x = f.x;
  p.z = f.z;
  const std::size_t ncol = f.columns();
  std::vector<std::uint8_t> valid(ncol);
  std::size_t n_valid = 0;
  // A column at the dry edge of the bed sees the surface in a few samples only: its mean is
  // one or two samples' noise and would set the largest spanwise speed of a station (the
  // paper's chute at 16 rpm: 0.25 m/s from 2 samples of 501). It counts from a tenth on.
  const double least = std::max(1.0, kLeastSurfaceShare * f.samples);
  for (std::size_t k = 0; k < ncol; ++k) n_valid += valid[k] = f.surface_samples[k] >= least;
  if (n_valid == 0) {
    throw InputError(p.path +
                     ": empty DEM fields (no column saw the surface in a tenth of the samples; "
                     "was the run averaged?)");
  }
  p.bed = f.bed_height;
  p.bed_valid = f.bed_height_valid;
  std::vector<double> se_vz(ncol, 0), se_vx(ncol, 0);
  p.bed_se.assign(ncol, 0);

  // Temporal standard error: from the run's own per-column spread if it stores one, else from
  // the snapshots taken while averaging (at least three), else none.
  const double from = f.average_from, to = f.average_to;
  std::vector<std::string> window;
  for (const auto& snap : info.snapshots) {
    if (snap.time_s >= from - 1e-9 && snap.time_s <= to + 1e-9) window.push_back(snap.name);
  }
  if (!info.snapshots.empty()) {
    p.last_snapshot = "snapshots/" + info.snapshots.back().name;
    p.last_snapshot_time = info.snapshots.back().time_s;
  }
  auto standard_error = [](const std::vector<double>& std, const std::vector<double>& n,
                           std::size_t k) { return n[k] > 1 ? std[k] / std::sqrt(n[k]) : 0.0; };
  if (!f.surface_velocity_z_std.empty() && !f.surface_velocity_x_std.empty()) {
    for (std::size_t k = 0; k < ncol; ++k) {
      se_vz[k] = standard_error(f.surface_velocity_z_std, f.surface_samples, k);
      se_vx[k] = standard_error(f.surface_velocity_x_std, f.surface_samples, k);
    }
    p.uncertainty =
        "DEM temporal standard error std/sqrt(samples) of fields/surface_velocity_*_std";
    if (!f.bed_height_std.empty()) {
      // Per column: the samples that had a bed there (older files: all samples).
      const std::vector<double> nb = f.bed_height_samples.empty()
                                         ? std::vector<double>(ncol, f.samples)
                                         : f.bed_height_samples;
      for (std::size_t k = 0; k < ncol; ++k) p.bed_se[k] = standard_error(f.bed_height_std, nb, k);
      p.uncertainty += " and fields/bed_height_std";
    }
  } else if (window.size() >= 3) {
    std::vector<double> s1z(ncol, 0), s2z(ncol, 0), s1x(ncol, 0), s2x(ncol, 0), s1b(ncol, 0),
        s2b(ncol, 0), nv(ncol, 0);
    for (const auto& name : window) {
      const SnapshotColumns c = ColumnsOf(dem::ReadSnapshot(file, name), p.x, f.y, p.z);
      for (std::size_t k = 0; k < ncol; ++k) {
        if (!c.surface.valid[k]) continue;
        s1z[k] += c.surface.vz[k];
        s2z[k] += c.surface.vz[k] * c.surface.vz[k];
        s1x[k] += c.surface.vx[k];
        s2x[k] += c.surface.vx[k] * c.surface.vx[k];
        s1b[k] += c.bed.height[k];
        s2b[k] += c.bed.height[k] * c.bed.height[k];
        nv[k] += 1;
      }
    }
    auto se = [](double s1, double s2, double n) {
      return n > 1 ? std::sqrt(std::max(0.0, (s2 - s1 * s1 / n) / (n - 1)) / n) : 0.0;
    };
    for (std::size_t k = 0; k < ncol; ++k) {
      se_vz[k] = se(s1z[k], s2z[k], nv[k]);
      se_vx[k] = se(s1x[k], s2x[k], nv[k]);
      p.bed_se[k] = se(s1b[k], s2b[k], nv[k]);
    }
    p.uncertainty = fmt::format(
        "DEM temporal standard error from the spread of {} snapshots in the averaging window "
        "[{:.4g}, {:.4g}] s (each one sample; the run file stores no per-column spread)",
        window.size(), from, to);
  } else {
    p.uncertainty = fmt::format(
        "DEM temporal standard error not available: the run file stores no per-column spread and "
        "only {} snapshot(s) fall in the averaging window [{:.4g}, {:.4g}] s (3 needed); taken as "
        "0",
        window.size(), from, to);
  }
  p.vz = {p.z, p.x, f.surface_velocity_z, valid};
  p.vx = {p.z, p.x, f.surface_velocity_x, valid};
  p.se_vz = {p.z, p.x, se_vz, valid};
  p.se_vx = {p.z, p.x, se_vx, valid};
  return p;
}

}  // namespace chutelab::compare::internal
