#include "chutelab/dem/run_file.h"

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>

#include "chutelab/core/config.h"
#include "chutelab/core/error.h"
#include "chutelab/core/product_checks.h"

namespace chutelab::dem {

namespace {

// A [z][x] dataset if present (empty if not), checked against the grid.
std::vector<double> OptionalColumns(const H5File& file, const std::string& name, const RunFields& f,
                                    const std::vector<std::uint8_t>* valid) {
  if (!file.Exists(name)) return {};
  CheckShape(file, name, f.z.size(), f.x.size());
  std::vector<double> v = ReadDoubles(file, name);
  CheckFinite(v, valid, file.path(), name);
  return v;
}

void WriteScaled(H5File& file, const std::string& name, const std::vector<double>& data,
                 const std::vector<std::uint64_t>& shape, const std::vector<const char*>& scales) {
  if (data.empty()) return;
  file.Write(name, data, shape);
  for (unsigned k = 0; k < scales.size(); ++k) file.AttachScale(name, k, scales[k]);
}

}  // namespace

namespace {
// The particle frames under `root` (snapshots/ or views/), in time order.
std::vector<SnapshotInfo> ListFrames(const H5File& file, const std::string& root) {
  std::vector<SnapshotInfo> frames;
  if (!file.Exists(root)) return frames;
  for (const std::string& name : file.List(root)) {
    const std::string group = root + "/" + name;
    if (!file.HasAttribute(group, "time")) {
      throw InputError(file.path() + ": " + group + " has no attribute time");
    }
    SnapshotInfo s;
    s.name = name;
    s.time_s = file.GetDoubleAttribute(group, "time");
    if (!std::isfinite(s.time_s)) {
      throw InputError(file.path() + ": " + group + ": time is not finite");
    }
    RequireDatasets(file, {group + "/radius"});
    const auto shape = file.Shape(group + "/radius");
    s.particles = shape.empty() ? 0 : static_cast<std::int64_t>(shape[0]);
    frames.push_back(s);
  }
  std::stable_sort(frames.begin(), frames.end(), [](const SnapshotInfo& a, const SnapshotInfo& b) {
    return a.time_s < b.time_s;
  });
  return frames;
}
}  // namespace

RunInfo ReadRunInfo(const H5File& file) {
  RunInfo info;
  const std::string& path = file.path();
  if (file.HasAttribute("/", "config")) info.config_yaml = file.GetStringAttribute("/", "config");
  YAML::Node config;
  try {
    if (!info.config_yaml.empty()) config = YAML::Load(info.config_yaml)["dem"];
  } catch (const YAML::Exception& e) {
    throw InputError(path + ": the config attribute is not YAML (" + e.what() + ")");
  }
  if (config && config.IsMap() && config["rpm"] && config["chute"] && config["chute"].IsMap() &&
      config["chute"]["z_axis"]) {
    const std::string source = path + " (config attribute)";
    info.rpm = FiniteYamlNumber(config["rpm"], source, "dem.rpm");
    info.z_axis_m = FiniteYamlNumber(config["chute"]["z_axis"], source, "dem.chute.z_axis");
    if (config["chute"]["radius"]) {
      info.radius_m = FiniteYamlNumber(config["chute"]["radius"], source, "dem.chute.radius");
    }
    info.scene_known = true;
  }
  info.snapshots = ListFrames(file, "snapshots");
  info.views = ListFrames(file, "views");
  return info;
}

RunFields ReadRunFields(const H5File& file) {
  RunFields f;
  const std::string& path = file.path();
  RequireDatasets(file, {"fields/x", "fields/y", "fields/z", "fields/surface_velocity_z",
                         "fields/surface_velocity_x", "fields/surface_samples", "fields/bed_height",
                         "fields/bed_height_valid"});
  f.x = ReadDoubles(file, "fields/x");
  f.y = ReadDoubles(file, "fields/y");
  f.z = ReadDoubles(file, "fields/z");
  if (f.x.empty() || f.y.empty() || f.z.empty()) throw InputError(path + ": empty field grid");
  for (const auto& [name, axis] :
       {std::pair{"fields/x", &f.x}, {"fields/y", &f.y}, {"fields/z", &f.z}}) {
    CheckFinite(*axis, nullptr, path, name);
    CheckIncreasing(*axis, path, name);
  }
  for (const char* name :
       {"fields/surface_velocity_z", "fields/surface_velocity_x", "fields/surface_samples",
        "fields/bed_height", "fields/bed_height_valid"}) {
    CheckShape(file, name, f.z.size(), f.x.size());
  }
  f.surface_samples = ReadDoubles(file, "fields/surface_samples");
  CheckFinite(f.surface_samples, nullptr, path, "fields/surface_samples");
  std::vector<std::uint8_t> surface_valid(f.surface_samples.size());
  for (std::size_t k = 0; k < surface_valid.size(); ++k) {
    surface_valid[k] = f.surface_samples[k] > 0;
  }
  f.surface_velocity_z = OptionalColumns(file, "fields/surface_velocity_z", f, &surface_valid);
  f.surface_velocity_x = OptionalColumns(file, "fields/surface_velocity_x", f, &surface_valid);
  f.surface_velocity_z_std =
      OptionalColumns(file, "fields/surface_velocity_z_std", f, &surface_valid);
  f.surface_velocity_x_std =
      OptionalColumns(file, "fields/surface_velocity_x_std", f, &surface_valid);
  f.bed_height_valid = file.Read<std::uint8_t>("fields/bed_height_valid").data;
  f.bed_height = OptionalColumns(file, "fields/bed_height", f, &f.bed_height_valid);
  f.bed_height_std = OptionalColumns(file, "fields/bed_height_std", f, &f.bed_height_valid);
  f.bed_height_samples = OptionalColumns(file, "fields/bed_height_samples", f, nullptr);
  const std::uint64_t cells = f.columns() * f.y.size();
  for (const auto& [name, data] : {std::pair{"fields/solid_fraction", &f.solid_fraction},
                                   {"fields/velocity_x", &f.velocity_x},
                                   {"fields/velocity_y", &f.velocity_y},
                                   {"fields/velocity_z", &f.velocity_z}}) {
    if (!file.Exists(name)) continue;
    *data = ReadDoubles(file, name);
    if (data->size() != cells) {
      throw InputError(fmt::format("{}: dataset {} holds {} values, expected {} x {} x {}", path,
                                   name, data->size(), f.z.size(), f.y.size(), f.x.size()));
    }
    CheckFinite(*data, nullptr, path, name);
  }
  if (file.HasAttribute("fields", "samples")) {
    f.samples = file.GetIntAttribute("fields", "samples");
  }
  if (file.HasAttribute("fields", "average_from")) {
    f.average_from = file.GetDoubleAttribute("fields", "average_from");
    f.average_to = file.GetDoubleAttribute("fields", "average_to");
  }
  return f;
}

Snapshot ReadSnapshot(const H5File& file, const std::string& name, const std::string& root) {
  const std::string g = root + "/" + name;
  RequireDatasets(file, {g + "/position", g + "/velocity", g + "/radius"});
  Snapshot s;
  s.time_s = file.HasAttribute(g, "time") ? file.GetDoubleAttribute(g, "time") : 0;
  s.position = file.Read<double>(g + "/position").data;
  s.velocity = file.Read<double>(g + "/velocity").data;
  s.radius = file.Read<double>(g + "/radius").data;
  const std::size_t n = s.radius.size();
  s.omega = file.Exists(g + "/omega") ? file.Read<double>(g + "/omega").data
                                      : std::vector<double>(3 * n, 0.0);
  if (file.Exists(g + "/id")) {
    s.id = file.Read<std::int64_t>(g + "/id").data;
  } else {
    for (std::size_t i = 0; i < n; ++i) s.id.push_back(static_cast<std::int64_t>(i) + 1);
  }
  if (s.position.size() != 3 * n || s.velocity.size() != 3 * n || s.omega.size() != 3 * n ||
      s.id.size() != n) {
    throw InputError(fmt::format(
        "{}: {}: position, velocity, omega, radius and id hold different particle counts ({}, "
        "{}, {}, {}, {} values)",
        file.path(), g, s.position.size(), s.velocity.size(), s.omega.size(), n, s.id.size()));
  }
  CheckFinite(s.position, nullptr, file.path(), g + "/position");
  CheckFinite(s.velocity, nullptr, file.path(), g + "/velocity");
  CheckFinite(s.radius, nullptr, file.path(), g + "/radius");
  return s;
}

RunTracers ReadRunTracers(const H5File& file) {
  RunTracers t;
  if (!file.Exists("tracers/id")) return t;
  RequireDatasets(file, {"tracers/frame", "tracers/time", "tracers/X", "tracers/Y", "tracers/Z"});
  t.id = file.Read<std::int64_t>("tracers/id").data;
  t.frame = file.Read<std::int64_t>("tracers/frame").data;
  t.time_s = file.Read<double>("tracers/time").data;
  const auto x = file.Read<double>("tracers/X").data;
  const auto y = file.Read<double>("tracers/Y").data;
  const auto z = file.Read<double>("tracers/Z").data;
  const std::size_t n = t.id.size();
  if (t.frame.size() != n || x.size() != n || y.size() != n || z.size() != n ||
      t.time_s.size() != n) {
    throw InputError(file.path() + ": tracers/ arrays differ in length");
  }
  t.position.resize(n);
  for (std::size_t i = 0; i < n; ++i) t.position[i] = {x[i], y[i], z[i]};
  return t;
}

void WriteRunFields(H5File& file, const RunFields& f) {
  const std::uint64_t nx = f.x.size(), ny = f.y.size(), nz = f.z.size();
  file.Write("fields/x", f.x);
  file.Write("fields/y", f.y);
  file.Write("fields/z", f.z);
  for (const auto& [name, data] : CellFields(f)) {
    WriteScaled(file, std::string("fields/") + name, *data, {nz, ny, nx},
                {"fields/z", "fields/y", "fields/x"});
  }
  for (const auto& [name, data] : ColumnFields(f)) {
    WriteScaled(file, std::string("fields/") + name, *data, {nz, nx}, {"fields/z", "fields/x"});
  }
  file.Write("fields/bed_height_valid", f.bed_height_valid, {nz, nx});
  file.SetAttribute("fields", "samples", f.samples);
  file.SetAttribute("fields", "average_from", f.average_from);
  file.SetAttribute("fields", "average_to", f.average_to);
}

void WriteSnapshot(H5File& file, const std::string& name, const Snapshot& s,
                   const std::string& root, bool with_omega) {
  const std::string g = root + "/" + name;
  const std::uint64_t n = s.size();
  file.Write(g + "/position", s.position, {n, 3});
  file.Write(g + "/velocity", s.velocity, {n, 3});
  if (with_omega) file.Write(g + "/omega", s.omega, {n, 3});
  file.Write(g + "/radius", s.radius, {n});
  file.Write(g + "/id", s.id, {n});
  file.SetAttribute(g, "time", s.time_s);
}

void WriteRunTracers(H5File& file, const RunTracers& t) {
  if (t.id.empty()) return;
  std::vector<double> x, y, z;
  for (const Eigen::Vector3d& p : t.position) {
    x.push_back(p.x());
    y.push_back(p.y());
    z.push_back(p.z());
  }
  file.Write("tracers/id", t.id);
  file.Write("tracers/frame", t.frame);
  file.Write("tracers/time", t.time_s);
  file.Write("tracers/X", x);
  file.Write("tracers/Y", y);
  file.Write("tracers/Z", z);
}

}  // namespace chutelab::dem
