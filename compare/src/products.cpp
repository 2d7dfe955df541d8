// Reading the PIV field, the bed-height map and the DEM run, with the checks that turn a wrong
// or empty input into one clear line naming the file.
#include "products.h"

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <numbers>

#include "chutelab/core/error.h"
#include "chutelab/core/hdf5.h"

namespace chutelab::compare::internal {

namespace {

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

void CheckIncreasing(const std::vector<double>& a, const std::string& path,
                     const std::string& name) {
  for (std::size_t k = 1; k < a.size(); ++k) {
    if (!(a[k] > a[k - 1])) {
      throw InputError(path + ": dataset " + name + " is not strictly increasing");
    }
  }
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

template <class T>
std::vector<double> ReadAsDouble(const H5File& file, const std::string& name) {
  const NdArray<T> a = file.Read<T>(name);
  return std::vector<double>(a.data.begin(), a.data.end());
}

std::vector<double> ReadDoubles(const H5File& file, const std::string& name) {
  // float32 fields (PIV) and float64 fields (bed height, DEM) alike.
  try {
    return ReadAsDouble<double>(file, name);
  } catch (const InputError&) {
    return ReadAsDouble<float>(file, name);
  }
}

// The verdict is computed from these numbers: a NaN or infinity where the product says the value
// is valid is a broken product (exit 2), never a pass or a fail.
void CheckFinite(const std::vector<double>& values, const std::vector<std::uint8_t>* valid,
                 const std::string& path, const std::string& name) {
  for (std::size_t k = 0; k < values.size(); ++k) {
    if ((valid == nullptr || (*valid)[k]) && !std::isfinite(values[k])) {
      throw InputError(fmt::format("{}: dataset {} holds {} at element {}{}", path, name, values[k],
                                   k, valid ? " (a valid node)" : ""));
    }
  }
}

// A number from a YAML text (a geometry file, a product's config attribute), finite.
double FiniteNumber(const YAML::Node& node, const std::string& source, const std::string& key) {
  double value = 0;
  try {
    value = node.as<double>();
  } catch (const YAML::Exception&) {
    throw InputError(source + ": " + key + " must be a number");
  }
  if (!std::isfinite(value)) throw InputError(source + ": " + key + " must be a finite number");
  return value;
}

void CheckShape(const H5File& file, const std::string& name, std::size_t rows, std::size_t cols) {
  const auto shape = file.Shape(name);
  if (shape.size() != 2 || shape[0] != rows || shape[1] != cols) {
    throw InputError(fmt::format("{}: dataset {} has shape {}, expected [{}, {}]", file.path(),
                                 name, fmt::join(shape, " x "), rows, cols));
  }
}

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
  std::vector<std::size_t> columns;
  for (std::size_t j = 0; j < x.size(); ++j) {
    if (std::abs(x[j] - centre) <= width / 2 + 1e-12) columns.push_back(j);
  }
  if (columns.empty() && !x.empty()) {
    std::size_t best = 0;
    for (std::size_t j = 1; j < x.size(); ++j) {
      if (std::abs(x[j] - centre) < std::abs(x[best] - centre)) best = j;
    }
    columns.push_back(best);
  }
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
  for (const char* name : {"x", "y", "mean/u", "mean/v", "std/u", "std/v", "count"}) {
    if (!file.Exists(name)) {
      throw InputError(p.path + ": dataset " + name + " missing (not a time-averaged PIV field)");
    }
  }
  for (const char* name : {"x", "y"}) {
    if (file.HasAttribute(name, "units") && file.GetStringAttribute(name, "units") != "px") {
      throw InputError(p.path + ": unknown units '" + file.GetStringAttribute(name, "units") +
                       "' of dataset " + name + " (expected px)");
    }
  }
  for (const char* name : {"u", "v"}) {
    if (file.Exists(name) && file.HasAttribute(name, "units") &&
        file.GetStringAttribute(name, "units") != "px/pair") {
      throw InputError(p.path + ": unknown units '" + file.GetStringAttribute(name, "units") +
                       "' of dataset " + name + " (expected px/pair)");
    }
  }
  const std::vector<double> x = ReadDoubles(file, "x"), y = ReadDoubles(file, "y");
  if (x.empty() || y.empty()) throw InputError(p.path + ": empty PIV product (no nodes)");
  CheckFinite(x, nullptr, p.path, "x");
  CheckFinite(y, nullptr, p.path, "y");
  CheckIncreasing(x, p.path, "x");
  CheckIncreasing(y, p.path, "y");
  for (const char* name : {"mean/u", "mean/v", "std/u", "std/v", "count"}) {
    CheckShape(file, name, y.size(), x.size());
  }
  const NdArray<std::int32_t> count = file.Read<std::int32_t>("count");
  std::vector<std::uint8_t> valid(count.size());
  std::size_t n_valid = 0, n_single = 0;
  for (std::size_t k = 0; k < count.size(); ++k) {
    valid[k] = count.data[k] > 0;
    n_valid += valid[k];
    n_single += count.data[k] == 1;
  }
  if (n_valid == 0) throw InputError(p.path + ": empty PIV product (no node with count > 0)");
  const std::vector<double> su = ReadDoubles(file, "std/u"), sv = ReadDoubles(file, "std/v");
  const std::vector<double> mean_u = ReadDoubles(file, "mean/u"),
                            mean_v = ReadDoubles(file, "mean/v");
  CheckFinite(mean_u, &valid, p.path, "mean/u");
  CheckFinite(mean_v, &valid, p.path, "mean/v");
  CheckFinite(su, &valid, p.path, "std/u");
  CheckFinite(sv, &valid, p.path, "std/v");
  std::vector<double> se_u(su.size(), 0), se_v(sv.size(), 0);
  for (std::size_t k = 0; k < su.size(); ++k) {
    if (count.data[k] > 1) {
      se_u[k] = su[k] / std::sqrt(static_cast<double>(count.data[k]));
      se_v[k] = sv[k] / std::sqrt(static_cast<double>(count.data[k]));
    }
  }
  const bool ensemble = file.HasAttribute("/", "ensemble") && file.GetIntAttribute("/", "ensemble");
  p.uncertainty = ensemble ? "PIV ensemble correlation: no standard error (0)"
                           : "PIV standard error std/sqrt(count)";
  if (!ensemble && n_single > 0) {
    p.uncertainty += fmt::format(" (0 at {} nodes with a single sample)", n_single);
  }
  p.u = {y, x, mean_u, valid};
  p.v = {y, x, mean_v, valid};
  p.se_u = {y, x, se_u, valid};
  p.se_v = {y, x, se_v, valid};
  const double file_dt = file.HasAttribute("/", "dt") ? file.GetDoubleAttribute("/", "dt") : 0;
  const double file_scale =
      file.HasAttribute("/", "px_per_m") ? file.GetDoubleAttribute("/", "px_per_m") : 0;
  if (file.HasAttribute("/", "rpm")) {
    CheckRpm(file.GetDoubleAttribute("/", "rpm"), run.rpm, "attribute rpm", p.path, yaml_source,
             run_index);
  }

  // The alignment: a geometry file, or scale + origin from the YAML.
  PivAlignment al = run.alignment;
  if (!run.piv_geometry.empty()) {
    if (!std::filesystem::exists(run.piv_geometry)) {
      throw InputError(fmt::format("{}: file not found (compare.runs[{}].piv_geometry in {})",
                                   run.piv_geometry, run_index, yaml_source));
    }
    YAML::Node g;
    try {
      g = YAML::LoadFile(run.piv_geometry);
    } catch (const YAML::Exception& e) {
      throw InputError(run.piv_geometry + ": not a YAML file (" + e.what() + ")");
    }
    const YAML::Node map = g["image_to_chute"];
    if (!map || !map["z"] || !map["x"]) {
      throw InputError(run.piv_geometry + ": image_to_chute {z: [a, b, c], x: [d, e, f]} missing");
    }
    try {
      const auto cz = map["z"].as<std::vector<double>>();
      const auto cx = map["x"].as<std::vector<double>>();
      if (cz.size() != 3 || cx.size() != 3) throw YAML::Exception(YAML::Mark(), "size");
      for (const double c : {cz[0], cz[1], cz[2], cx[0], cx[1], cx[2]}) {
        if (!std::isfinite(c)) {
          throw InputError(run.piv_geometry + ": image_to_chute must hold finite numbers");
        }
      }
      std::copy(cz.begin(), cz.end(), al.z_from_px.begin());
      std::copy(cx.begin(), cx.end(), al.x_from_px.begin());
      al.px_per_m = g["px_per_m"] ? FiniteNumber(g["px_per_m"], run.piv_geometry, "px_per_m") : 0;
      al.dt_s = g["dt_s"] ? FiniteNumber(g["dt_s"], run.piv_geometry, "dt_s") : 0;
      al.rpm = g["rpm"] ? FiniteNumber(g["rpm"], run.piv_geometry, "rpm") : -1;
    } catch (const YAML::Exception&) {
      throw InputError(run.piv_geometry +
                       ": image_to_chute.z and .x must be three numbers each; px_per_m, dt_s, "
                       "rpm numbers");
    }
    for (const char* key : {"units", "length_unit"}) {
      if (g[key] && g[key].as<std::string>() != "m") {
        throw InputError(run.piv_geometry + ": unknown units '" + g[key].as<std::string>() + "' (" +
                         key + "); the chute frame is in m");
      }
    }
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
                     ": image_to_chute is singular (z and x along the same image axis)");
  }
  const double scale_of_map = 1 / std::sqrt(std::abs(det));  // px per m
  if (al.px_per_m > 0 && std::abs(al.px_per_m - scale_of_map) > 1e-3 * al.px_per_m) {
    throw InputError(fmt::format("{}: px_per_m = {} but image_to_chute scales {} px per m",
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
  for (const char* name : {"z", "x", "height", "valid"}) {
    if (!file.Exists(name)) throw InputError(b.path + ": dataset " + name + " missing");
  }
  b.z = ReadDoubles(file, "z");
  b.x = ReadDoubles(file, "x");
  if (b.z.empty() || b.x.empty()) throw InputError(b.path + ": empty bed-height product");
  CheckIncreasing(b.z, b.path, "z");
  CheckIncreasing(b.x, b.path, "x");
  CheckShape(file, "height", b.z.size(), b.x.size());
  CheckShape(file, "valid", b.z.size(), b.x.size());
  b.height = ReadDoubles(file, "height");
  b.valid = file.Read<std::uint8_t>("valid").data;
  std::size_t n = 0;
  for (std::size_t k = 0; k < b.valid.size(); ++k) {
    if (!std::isfinite(b.height[k])) b.valid[k] = 0;
    n += b.valid[k];
  }
  if (n == 0) throw InputError(b.path + ": empty bed-height product (no valid column)");
  if (file.Exists("y")) {
    const std::vector<double> y = ReadDoubles(file, "y");
    if (y.size() > 1) b.se_m = (y[1] - y[0]) / std::sqrt(12.0);
  }
  if (file.HasAttribute("/", "rpm")) {
    CheckRpm(file.GetDoubleAttribute("/", "rpm"), run.rpm, "attribute rpm", b.path, yaml_source,
             run_index);
  }
  return b;
}

namespace {

// Per-snapshot surface velocity and bed height of each (z, x) column, the way the run file's
// averages are made (dem/src/run.cpp): the mean over particles within one diameter of the
// column's top, and the half-maximum of the solid-fraction profile scanned from the top.
struct SnapshotColumns {
  std::vector<double> vz, vx, bed;
  std::vector<std::uint8_t> valid;
};

SnapshotColumns ColumnsOf(const H5File& file, const std::string& group,
                          const std::vector<double>& xs, const std::vector<double>& ys,
                          const std::vector<double>& zs) {
  const auto pos = file.Read<double>(group + "/position").data;
  const auto vel = file.Read<double>(group + "/velocity").data;
  const auto rad = file.Read<double>(group + "/radius").data;
  const std::size_t nx = xs.size(), ny = ys.size(), nz = zs.size(), n = rad.size();
  if (pos.size() != 3 * n || vel.size() != 3 * n) {
    throw InputError(
        fmt::format("{}: {}: position, velocity and radius hold different particle "
                    "counts ({}, {}, {} values)",
                    file.path(), group, pos.size(), vel.size(), n));
  }
  CheckFinite(pos, nullptr, file.path(), group + "/position");
  CheckFinite(vel, nullptr, file.path(), group + "/velocity");
  CheckFinite(rad, nullptr, file.path(), group + "/radius");
  const double dx = nx > 1 ? xs[1] - xs[0] : 1, dy = ny > 1 ? ys[1] - ys[0] : 1,
               dz = nz > 1 ? zs[1] - zs[0] : 1;
  const double x0 = xs[0] - dx / 2, y0 = ys[0] - dy / 2, z0 = zs[0] - dz / 2;
  std::vector<double> top(nx * nz, -1e30), volume(nx * ny * nz, 0);
  std::vector<long> col(n, -1);
  double d = 0;
  for (std::size_t i = 0; i < n; ++i) {
    d = std::max(d, 2 * rad[i]);
    const long ix = static_cast<long>(std::floor((pos[3 * i] - x0) / dx));
    const long iz = static_cast<long>(std::floor((pos[3 * i + 2] - z0) / dz));
    if (ix < 0 || ix >= static_cast<long>(nx) || iz < 0 || iz >= static_cast<long>(nz)) continue;
    col[i] = iz * static_cast<long>(nx) + ix;
    const double y = pos[3 * i + 1], r = rad[i];
    top[col[i]] = std::max(top[col[i]], y);
    auto below = [&](double t) {
      t = std::clamp(t, -r, r);
      return std::numbers::pi * (r + t) * (r + t) * (2 * r - t) / 3;
    };
    const long lo = std::max(0L, static_cast<long>(std::floor((y - r - y0) / dy)));
    const long hi =
        std::min(static_cast<long>(ny) - 1, static_cast<long>(std::floor((y + r - y0) / dy)));
    for (long k = lo; k <= hi; ++k) {
      const double ya = y0 + k * dy - y;
      volume[(iz * ny + k) * nx + ix] += below(ya + dy) - below(ya);
    }
  }
  SnapshotColumns c;
  c.vz.assign(nx * nz, 0);
  c.vx.assign(nx * nz, 0);
  c.bed.assign(nx * nz, 0);
  c.valid.assign(nx * nz, 0);
  std::vector<double> count(nx * nz, 0);
  for (std::size_t i = 0; i < n; ++i) {
    if (col[i] < 0 || pos[3 * i + 1] < top[col[i]] - d) continue;
    c.vz[col[i]] += vel[3 * i + 2];
    c.vx[col[i]] += vel[3 * i];
    count[col[i]] += 1;
  }
  for (std::size_t k = 0; k < nx * nz; ++k) {
    if (count[k] == 0) continue;
    c.vz[k] /= count[k];
    c.vx[k] /= count[k];
    c.valid[k] = 1;
    const std::size_t iz = k / nx, ix = k % nx;
    double peak = 0;
    for (std::size_t iy = 0; iy < ny; ++iy) peak = std::max(peak, volume[(iz * ny + iy) * nx + ix]);
    for (std::size_t iy = ny; iy-- > 0 && peak > 0;) {
      const double f = volume[(iz * ny + iy) * nx + ix];
      if (f < peak / 2) continue;
      const double above = iy + 1 < ny ? volume[(iz * ny + iy + 1) * nx + ix] : 0;
      c.bed[k] = y0 + (iy + 0.5 + (f - peak / 2) / (f - above)) * dy;
      break;
    }
  }
  return c;
}

}  // namespace

DemProduct ReadDem(const RunInputs& run, const std::string& yaml_source, std::size_t run_index) {
  DemProduct p;
  p.path = run.dem;
  const H5File file = OpenProduct(run.dem, "dem", "dem_run", yaml_source, run_index);
  if (!file.HasAttribute("/", "config")) {
    throw InputError(p.path + ": no config attribute: its rotation rate and axis are unknown");
  }
  YAML::Node config;
  try {
    config = YAML::Load(file.GetStringAttribute("/", "config"))["dem"];
    if (!config || !config.IsMap() || !config["rpm"] || !config["chute"] ||
        !config["chute"].IsMap() || !config["chute"]["z_axis"]) {
      throw InputError(p.path + ": the config attribute lacks dem.rpm or dem.chute.z_axis");
    }
  } catch (const YAML::Exception& e) {
    throw InputError(p.path + ": the config attribute is not YAML (" + e.what() + ")");
  }
  const std::string config_source = p.path + " (config attribute)";
  p.rpm = FiniteNumber(config["rpm"], config_source, "dem.rpm");
  p.z_axis_m = FiniteNumber(config["chute"]["z_axis"], config_source, "dem.chute.z_axis");
  p.radius_m = config["chute"]["radius"]
                   ? FiniteNumber(config["chute"]["radius"], config_source, "dem.chute.radius")
                   : 0.035;
  CheckRpm(p.rpm, run.rpm, "dem.rpm in its config", p.path, yaml_source, run_index);

  for (const char* name : {"fields/x", "fields/y", "fields/z", "fields/surface_velocity_z",
                           "fields/surface_velocity_x", "fields/surface_samples",
                           "fields/bed_height", "fields/bed_height_valid"}) {
    if (!file.Exists(name)) throw InputError(p.path + ": dataset " + name + " missing");
  }
  p.x = ReadDoubles(file, "fields/x");
  p.z = ReadDoubles(file, "fields/z");
  const std::vector<double> ys = ReadDoubles(file, "fields/y");
  if (p.x.empty() || p.z.empty() || ys.empty()) throw InputError(p.path + ": empty field grid");
  CheckFinite(p.x, nullptr, p.path, "fields/x");
  CheckFinite(ys, nullptr, p.path, "fields/y");
  CheckFinite(p.z, nullptr, p.path, "fields/z");
  CheckIncreasing(ys, p.path, "fields/y");
  CheckIncreasing(p.x, p.path, "fields/x");
  CheckIncreasing(p.z, p.path, "fields/z");
  for (const char* name :
       {"fields/surface_velocity_z", "fields/surface_velocity_x", "fields/surface_samples",
        "fields/bed_height", "fields/bed_height_valid"}) {
    CheckShape(file, name, p.z.size(), p.x.size());
  }
  const std::vector<double> samples = ReadDoubles(file, "fields/surface_samples");
  std::vector<std::uint8_t> valid(samples.size());
  std::size_t n_valid = 0;
  for (std::size_t k = 0; k < samples.size(); ++k) n_valid += valid[k] = samples[k] > 0;
  if (n_valid == 0) {
    throw InputError(p.path + ": empty DEM fields (no column was sampled; was the run averaged?)");
  }
  p.bed = ReadDoubles(file, "fields/bed_height");
  p.bed_valid = file.Read<std::uint8_t>("fields/bed_height_valid").data;
  CheckFinite(samples, nullptr, p.path, "fields/surface_samples");
  CheckFinite(p.bed, &p.bed_valid, p.path, "fields/bed_height");
  const std::size_t ncol = p.z.size() * p.x.size();
  std::vector<double> se_vz(ncol, 0), se_vx(ncol, 0);
  p.bed_se.assign(ncol, 0);

  // Temporal standard error: from the run's own per-column spread if it stores one, else from
  // the snapshots taken while averaging (at least three), else none.
  double from = 0, to = 0;
  if (file.HasAttribute("fields", "average_from")) {
    from = file.GetDoubleAttribute("fields", "average_from");
    to = file.GetDoubleAttribute("fields", "average_to");
  }
  std::vector<std::string> window;
  if (file.Exists("snapshots")) {
    std::vector<std::string> names = file.List("snapshots");
    std::sort(names.begin(), names.end());
    for (const auto& name : names) {
      const std::string g = "snapshots/" + name;
      const double t = file.HasAttribute(g, "time") ? file.GetDoubleAttribute(g, "time") : -1;
      if (t >= from - 1e-9 && t <= to + 1e-9) window.push_back(g);
      p.last_snapshot = g;
      p.last_snapshot_time = t;
    }
  }
  if (file.Exists("fields/surface_velocity_z_std") &&
      file.Exists("fields/surface_velocity_x_std")) {
    const auto sz = ReadDoubles(file, "fields/surface_velocity_z_std");
    const auto sx = ReadDoubles(file, "fields/surface_velocity_x_std");
    if (sz.size() != ncol || sx.size() != ncol) {
      throw InputError(p.path + ": fields/surface_velocity_*_std do not match the field grid");
    }
    CheckFinite(sz, &valid, p.path, "fields/surface_velocity_z_std");
    CheckFinite(sx, &valid, p.path, "fields/surface_velocity_x_std");
    for (std::size_t k = 0; k < ncol; ++k) {
      if (samples[k] > 1) {
        se_vz[k] = sz[k] / std::sqrt(samples[k]);
        se_vx[k] = sx[k] / std::sqrt(samples[k]);
      }
    }
    p.uncertainty =
        "DEM temporal standard error std/sqrt(samples) of fields/surface_velocity_*_std";
    if (file.Exists("fields/bed_height_std")) {
      const auto sb = ReadDoubles(file, "fields/bed_height_std");
      if (sb.size() != ncol) {
        throw InputError(p.path + ": fields/bed_height_std does not match the field grid");
      }
      CheckFinite(sb, &p.bed_valid, p.path, "fields/bed_height_std");
      const double n = static_cast<double>(file.GetIntAttribute("fields", "samples"));
      for (std::size_t k = 0; k < ncol; ++k) p.bed_se[k] = n > 1 ? sb[k] / std::sqrt(n) : 0;
    }
  } else if (window.size() >= 3) {
    std::vector<double> s1z(ncol, 0), s2z(ncol, 0), s1x(ncol, 0), s2x(ncol, 0), s1b(ncol, 0),
        s2b(ncol, 0), nv(ncol, 0);
    for (const auto& g : window) {
      const SnapshotColumns c = ColumnsOf(file, g, p.x, ys, p.z);
      for (std::size_t k = 0; k < ncol; ++k) {
        if (!c.valid[k]) continue;
        s1z[k] += c.vz[k];
        s2z[k] += c.vz[k] * c.vz[k];
        s1x[k] += c.vx[k];
        s2x[k] += c.vx[k] * c.vx[k];
        s1b[k] += c.bed[k];
        s2b[k] += c.bed[k] * c.bed[k];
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
  const std::vector<double> vz = ReadDoubles(file, "fields/surface_velocity_z"),
                            vx = ReadDoubles(file, "fields/surface_velocity_x");
  CheckFinite(vz, &valid, p.path, "fields/surface_velocity_z");
  CheckFinite(vx, &valid, p.path, "fields/surface_velocity_x");
  p.vz = {p.z, p.x, vz, valid};
  p.vx = {p.z, p.x, vx, valid};
  p.se_vz = {p.z, p.x, se_vz, valid};
  p.se_vx = {p.z, p.x, se_vx, valid};
  return p;
}

}  // namespace chutelab::compare::internal
