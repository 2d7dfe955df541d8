#include "chutelab/synth/piv_geometry.h"

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <cmath>

#include "chutelab/core/config.h"
#include "chutelab/core/error.h"
#include "chutelab/core/output.h"

namespace chutelab::synth {

void WritePivGeometry(const PivGeometry& g, const std::string& path) {
  // Numbers are written as text at a fixed precision, so the file reads (and diffs) the same.
  auto seq = [](YAML::Emitter& e, const auto& values, const char* format) {
    e << YAML::Flow << YAML::BeginSeq;
    for (const auto v : values) e << fmt::format(fmt::runtime(format), v);
    e << YAML::EndSeq;
  };
  YAML::Emitter e;
  e << YAML::Comment(
      "PIV geometry of these frames (chutelab render dem). Image coordinates: origin at the\n"
      "centre of the top-left pixel, x right, y down. Chute (z, x) in metres on the plane\n"
      "y = surface_y_m:  z = a x_px + b y_px + c,  x = d x_px + e y_px + f.\n"
      "Frames pair as ab: pair k = frames 2k, 2k+1, dt_s apart, centred on the DEM\n"
      "snapshot at time snapshot_times_s[k].");
  e << YAML::BeginMap;
  e << YAML::Key << "px_per_m" << YAML::Value << fmt::format("{:.9g}", g.px_per_m);
  e << YAML::Key << "dt_s" << YAML::Value << fmt::format("{:.9g}", g.dt_s);
  e << YAML::Key << "surface_y_m" << YAML::Value << fmt::format("{:.9g}", g.surface_y_m);
  e << YAML::Key << "image_size" << YAML::Value;
  seq(e, g.image_size, "{}");
  e << YAML::Key << "chute_from_image" << YAML::Value << YAML::BeginMap << YAML::Key << "z"
    << YAML::Value;
  seq(e, g.z_from_px, "{:.12g}");
  e << YAML::Key << "x" << YAML::Value;
  seq(e, g.x_from_px, "{:.12g}");
  e << YAML::EndMap;
  e << YAML::Key << "affine_rms_m" << YAML::Value << fmt::format("{:.3g}", g.affine_rms_m);
  e << YAML::Key << "snapshot_times_s" << YAML::Value;
  seq(e, g.snapshot_times_s, "{:.6g}");
  if (g.rpm >= 0) e << YAML::Key << "rpm" << YAML::Value << fmt::format("{:.9g}", g.rpm);
  e << YAML::EndMap;
  std::string text = std::string(e.c_str()) + "\n";
  if (g.path_rms_max_px) {
    text +=
        fmt::format("# measured: DEM path vs straight line over dt, RMS {:.4f} px, max {:.4f} px\n",
                    (*g.path_rms_max_px)[0], (*g.path_rms_max_px)[1]);
  }
  WriteFileAtomically(path, text);
}

PivGeometry ReadPivGeometry(const std::string& path) {
  YAML::Node node;
  try {
    node = YAML::LoadFile(path);
  } catch (const YAML::Exception& e) {
    throw InputError(path + ": not a YAML file (" + e.what() + ")");
  }
  // chute_from_image; image_to_chute is its older name.
  const char* key = node["chute_from_image"] ? "chute_from_image" : "image_to_chute";
  const YAML::Node map = node[key];
  if (!map || !map["z"] || !map["x"]) {
    throw InputError(path + ": chute_from_image {z: [a, b, c], x: [d, e, f]} missing");
  }
  PivGeometry g;
  try {
    const auto cz = map["z"].as<std::vector<double>>();
    const auto cx = map["x"].as<std::vector<double>>();
    if (cz.size() != 3 || cx.size() != 3) throw YAML::Exception(YAML::Mark(), "size");
    for (const double c : {cz[0], cz[1], cz[2], cx[0], cx[1], cx[2]}) {
      if (!std::isfinite(c)) throw InputError(path + ": " + key + " must hold finite numbers");
    }
    std::copy(cz.begin(), cz.end(), g.z_from_px.begin());
    std::copy(cx.begin(), cx.end(), g.x_from_px.begin());
    if (node["px_per_m"]) g.px_per_m = FiniteYamlNumber(node["px_per_m"], path, "px_per_m");
    if (node["dt_s"]) g.dt_s = FiniteYamlNumber(node["dt_s"], path, "dt_s");
    if (node["rpm"]) g.rpm = FiniteYamlNumber(node["rpm"], path, "rpm");
    if (node["surface_y_m"]) {
      g.surface_y_m = FiniteYamlNumber(node["surface_y_m"], path, "surface_y_m");
    }
  } catch (const YAML::Exception&) {
    throw InputError(path + ": " + key +
                     ".z and .x must be three numbers each; px_per_m, dt_s, rpm numbers");
  }
  for (const char* unit_key : {"units", "length_unit"}) {
    if (node[unit_key] && node[unit_key].as<std::string>() != "m") {
      throw InputError(path + ": unknown units '" + node[unit_key].as<std::string>() + "' (" +
                       unit_key + "); the chute frame is in m");
    }
  }
  return g;
}

}  // namespace chutelab::synth
