// The `compare` section of a validation YAML.
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "chutelab/compare/compare.h"
#include "chutelab/core/error.h"

namespace chutelab::compare {

namespace {

std::string Substitute(std::string path, const std::string& name, const std::string& value) {
  const std::string token = "${" + name + "}";
  for (std::size_t at = path.find(token); at != std::string::npos; at = path.find(token)) {
    path.replace(at, token.size(), value);
  }
  return path;
}

// An image axis written as "+x", "-x", "+y" or "-y": unit vector in (x_px, y_px).
std::array<double, 2> ImageAxis(const ConfigNode& node, std::string_view key,
                                const std::string& fallback) {
  std::string text = fallback;
  node.Get(key, &text);
  if (text == "+x" || text == "x") return {1, 0};
  if (text == "-x") return {-1, 0};
  if (text == "+y" || text == "y") return {0, 1};
  if (text == "-y") return {0, -1};
  node.Fail(key, "unknown image axis '" + text + "'; valid: +x, -x, +y, -y");
}

}  // namespace

CompareOptions CompareOptions::FromConfig(const ConfigNode& node,
                                          const std::string& default_base_dir,
                                          const std::string& default_samples_dir) {
  CompareOptions o;
  std::string base_dir = default_base_dir, samples_dir = default_samples_dir;
  node.Get("base_dir", &base_dir);
  node.Get("samples_dir", &samples_dir);
  auto resolve = [&](std::string path) {
    if (path.empty()) return path;
    path = Substitute(Substitute(path, "samples_dir", samples_dir), "base_dir", base_dir);
    if (path.find("${") != std::string::npos) {
      throw InputError(node.source() + ": unknown variable in path '" + path +
                       "' (known: ${base_dir}, ${samples_dir})");
    }
    std::filesystem::path p(path);
    if (p.is_relative() && !base_dir.empty()) p = std::filesystem::path(base_dir) / p;
    return p.lexically_normal().string();
  };

  std::string length_unit = "m";
  node.Get("length_unit", &length_unit);
  double unit = 1;
  if (length_unit == "m") {
    unit = 1;
  } else if (length_unit == "cm") {
    unit = 0.01;
  } else if (length_unit == "mm") {
    unit = 0.001;
  } else {
    node.Fail("length_unit", "unknown unit '" + length_unit + "'; valid: m, cm, mm");
  }

  const std::vector<ConfigNode> runs = node.ChildList("runs");
  if (runs.empty()) node.Fail("runs", "is required: one entry per rotation rate");
  for (const ConfigNode& r : runs) {
    RunInputs run;
    r.Require("rpm", &run.rpm);
    for (auto [key, target] : {std::pair<const char*, std::string*>{"piv", &run.piv},
                               {"bed", &run.bed},
                               {"dem", &run.dem}}) {
      r.Get(key, target);
      *target = resolve(*target);
    }
    r.Get("piv_geometry", &run.piv_geometry);
    run.piv_geometry = resolve(run.piv_geometry);
    for (const ConfigNode& peer : r.ChildList("peers")) {
      PeerRun p;
      peer.Require("name", &p.name);
      peer.Require("dem", &p.dem);
      if (p.name.empty()) peer.Fail("name", "must not be empty");
      for (const PeerRun& other : run.peers) {
        if (other.name == p.name) peer.Fail("name", "'" + p.name + "' is given twice");
      }
      p.dem = resolve(p.dem);
      run.peers.push_back(p);
    }
    if (r.Has("piv_alignment")) {
      if (!run.piv_geometry.empty()) {
        r.Fail("piv_alignment", "give either piv_geometry or piv_alignment, not both");
      }
      // Scale and origin: pixel origin_px lies at chute (z, x) = origin_m; chute z runs along
      // image axis `streamwise_axis`, chute x along `spanwise_axis`.
      const ConfigNode a = r.Child("piv_alignment");
      PivAlignment& al = run.alignment;
      a.Require("px_per_m", &al.px_per_m);
      a.Get("dt_s", &al.dt_s);
      std::vector<double> origin_px{0, 0}, origin_m{0, 0};
      a.Get("origin_px", &origin_px);
      a.Get("origin_m", &origin_m);
      if (origin_px.size() != 2) a.Fail("origin_px", "must be [x_px, y_px]");
      if (origin_m.size() != 2) a.Fail("origin_m", "must be [z, x] in metres");
      if (!(al.px_per_m > 0)) a.Fail("px_per_m", "must be > 0");
      const auto ez = ImageAxis(a, "streamwise_axis", "+x");
      const auto ex = ImageAxis(a, "spanwise_axis", "+y");
      if (ez[0] * ex[0] + ez[1] * ex[1] != 0) {
        a.Fail("spanwise_axis", "must be perpendicular to streamwise_axis");
      }
      const double m = 1 / al.px_per_m;
      al.z_from_px = {ez[0] * m, ez[1] * m,
                      origin_m[0] - m * (ez[0] * origin_px[0] + ez[1] * origin_px[1])};
      al.x_from_px = {ex[0] * m, ex[1] * m,
                      origin_m[1] - m * (ex[0] * origin_px[0] + ex[1] * origin_px[1])};
      al.source = r.PathOf("piv_alignment") + " in " + node.source();
      al.given = true;
    }
    o.runs.push_back(run);
  }
  node.Get("extra_inputs", &o.extra_inputs);
  for (auto& p : o.extra_inputs) p = resolve(p);

  node.Get("stations", &o.stations_m);
  for (auto& z : o.stations_m) z *= unit;
  const ConfigNode profile = node.Child("profile");
  profile.Get("half_width", &o.profile_half_width_m);
  profile.Get("spacing", &o.profile_spacing_m);
  o.profile_half_width_m *= unit;
  o.profile_spacing_m *= unit;
  const ConfigNode bed = node.Child("bed");
  bed.Get("band_centre", &o.band_centre_m);
  bed.Get("band_width", &o.band_width_m);
  bed.Get("spacing", &o.bed_spacing_m);
  o.band_centre_m *= unit;
  o.band_width_m *= unit;
  o.bed_spacing_m *= unit;

  const ConfigNode align = node.Child("alignment");
  std::string shift = "auto";
  align.Get("shift", &shift);
  if (shift == "auto") {
    o.auto_shift = true;
  } else {
    o.auto_shift = false;
    try {
      std::size_t used = 0;
      o.shift_m = std::stod(shift, &used) * unit;
      if (used != shift.size()) throw std::invalid_argument(shift);
    } catch (const std::exception&) {
      align.Fail("shift", "must be 'auto' or a length, got '" + shift + "'");
    }
  }
  align.Get("search_min", &o.search_min_m);
  align.Get("search_max", &o.search_max_m);
  align.Get("search_step", &o.search_step_m);
  align.Get("min_overlap_fraction", &o.min_overlap_fraction);
  align.GetEnum("weighting", &o.alignment_weighting, kAlignmentWeightingNames);
  align.Get("axis_tolerance", &o.axis_tolerance_m);
  for (double* v : {&o.search_min_m, &o.search_max_m, &o.search_step_m, &o.axis_tolerance_m}) {
    *v *= unit;
  }
  const ConfigNode experiment = node.Child("experiment");
  if (experiment.Has("axis_z")) {
    double z = 0;
    experiment.Get("axis_z", &z);
    o.experiment_axis_z_m = z * unit;
  }

  const ConfigNode tol = node.Child("tolerances");
  tol.Get("k_sigma", &o.k_sigma);
  node.Get("peer_scatter_factor", &o.peer_scatter_factor);
  for (auto [key, t] : {std::pair<const char*, Tolerance*>{"streamwise", &o.streamwise},
                        {"spanwise", &o.spanwise},
                        {"bed_height", &o.bed_height}}) {
    const ConfigNode c = tol.Child(key);
    c.Get("nrms_max", &t->nrms_max);
    c.Get("rms_abs_max", &t->rms_abs_max);  // m/s for velocities, length_unit for bed height
    c.Get("within_fraction_min", &t->within_fraction_min);
  }
  o.bed_height.rms_abs_max *= unit;
  const ConfigNode report = node.Child("report");
  report.Get("title", &o.title);
  if (report.Has("python")) {
    // A shared config must not name a program for compare to start: only --python does.
    report.Fail("python",
                "is not read from a config (a shared file would choose the program compare "
                "starts); pass --python on the command line");
  }
  o.config_source = node.source();

  std::string why;
  if (!o.IsValid(&why)) throw InputError(node.SourceFor(why) + ": compare." + why);
  return o;
}

bool CompareOptions::IsValid(std::string* why) const {
  auto fail = [why](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  for (std::size_t i = 0; i < runs.size(); ++i) {
    if (!std::isfinite(runs[i].rpm)) return fail(fmt::format("runs[{}].rpm: must be finite", i));
    for (std::size_t j = 0; j < i; ++j) {
      if (runs[j].rpm == runs[i].rpm) {
        return fail(fmt::format("runs[{}].rpm = {}: the same rate as runs[{}]", i, runs[i].rpm, j));
      }
    }
  }
  if (stations_m.empty()) return fail("stations: at least one station is needed");
  if (!(profile_half_width_m > 0) || !(profile_spacing_m > 0)) {
    return fail(fmt::format("profile.half_width = {}, profile.spacing = {}: must be > 0",
                            profile_half_width_m, profile_spacing_m));
  }
  if (!(band_width_m > 0) || !(bed_spacing_m > 0)) {
    return fail(fmt::format("bed.band_width = {}, bed.spacing = {}: must be > 0", band_width_m,
                            bed_spacing_m));
  }
  if (!(search_max_m >= search_min_m) || !(search_step_m > 0)) {
    return fail(
        fmt::format("alignment.search_min/max/step = {}/{}/{}: need max >= min and step > 0",
                    search_min_m, search_max_m, search_step_m));
  }
  if ((search_max_m - search_min_m) / search_step_m > 1e5) {
    return fail("alignment: more than 1e5 shifts to search; increase search_step");
  }
  if (!(min_overlap_fraction > 0 && min_overlap_fraction <= 1)) {
    return fail(fmt::format("alignment.min_overlap_fraction = {}: must be in (0, 1]",
                            min_overlap_fraction));
  }
  if (!(k_sigma > 0)) return fail(fmt::format("tolerances.k_sigma = {}: must be > 0", k_sigma));
  if (!(peer_scatter_factor >= 1)) {
    return fail(
        fmt::format("peer_scatter_factor = {}: must be >= 1 (the scatter of one seed "
                    "is at least its temporal standard error)",
                    peer_scatter_factor));
  }
  for (auto [name, t] : {std::pair<const char*, const Tolerance*>{"streamwise", &streamwise},
                         {"spanwise", &spanwise},
                         {"bed_height", &bed_height}}) {
    if (!(t->nrms_max >= 0) || !(t->rms_abs_max >= 0) ||
        !(t->within_fraction_min >= 0 && t->within_fraction_min <= 1)) {
      return fail(fmt::format(
          "tolerances.{}: nrms_max and rms_abs_max must be >= 0, within_fraction_min in [0, 1]",
          name));
    }
  }
  return true;
}

}  // namespace chutelab::compare
