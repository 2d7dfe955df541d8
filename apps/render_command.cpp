// chutelab render: synthetic recordings with exact truth.
//   chutelab render piv --out DIR [--config render.yaml]      PIV image pairs + truth.csv
//   chutelab render tracers --rig rig.yaml --out DIR          3-camera tracer frames + truth
//   chutelab render plates --rig rig.yaml --out DIR           dot plates at several heights
//   chutelab render dem --run run.h5 --out DIR [--config]    a DEM run as the lab records it
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <sstream>

#include "chutelab/core/error.h"
#include "chutelab/core/hdf5.h"
#include "chutelab/core/image.h"
#include "chutelab/core/output.h"
#include "chutelab/core/text_table.h"
#include "chutelab/dem/run_file.h"
#include "chutelab/synth/dem_render.h"
#include "chutelab/synth/dot_plate.h"
#include "chutelab/synth/particle_images.h"
#include "chutelab/synth/rig.h"
#include "chutelab/synth/scene_renderer.h"
#include "chutelab/synth/tracers.h"
#include "command.h"

namespace chutelab::app {
namespace {

namespace fs = std::filesystem;

// A folder inside the output folder that the run has claimed.
void MakeFolder(const std::string& path) {
  std::error_code error;
  fs::create_directories(path, error);
  if (error) throw IoError(fmt::format("{}: cannot create folder: {}", path, error.message()));
}

synth::AnalyticFlow ReadFlow(const ConfigNode& node, synth::AnalyticFlow flow) {
  node.GetEnum("kind", &flow.kind, synth::kFlowKindNames);
  node.Get("u_px", &flow.u_px);
  node.Get("v_px", &flow.v_px);
  node.Get("shear_rate", &flow.shear_rate);
  node.Get("amplitude_px", &flow.amplitude_px);
  node.Get("wavelength_px", &flow.wavelength_px);
  node.Get("peak_px", &flow.peak_px);
  node.Get("core_radius_px", &flow.core_radius_px);
  node.Get("x0_px", &flow.x0_px);
  node.Get("y0_px", &flow.y0_px);
  return flow;
}

struct RenderPivArgs {
  CommonOptions* common = nullptr;
  std::string out;
};

void RenderPiv(const RenderPivArgs& args) {
  Config config = LoadConfig(*args.common);
  const ConfigNode node = config.Root().Child("render_piv");
  std::string kind = "granular";
  int pairs = 4;
  double truth_step_px = 8;
  node.Get("kind", &kind);
  node.Get("pairs", &pairs);
  node.Get("truth_step_px", &truth_step_px);
  if (kind != "granular" && kind != "particles") {
    node.Fail("kind", "unknown value '" + kind + "'; valid: granular, particles");
  }
  if (pairs < 1) node.Fail("pairs", "must be >= 1");
  if (truth_step_px <= 0) node.Fail("truth_step_px", "must be > 0");
  // Default: a chute-like surface flow, 3 px per pair downstream plus a gentle shear across.
  synth::AnalyticFlow flow = synth::AnalyticFlow::Shear(0.01, 128);
  flow.u_px = 3.0;
  flow.v_px = 0.5;
  flow = ReadFlow(node.Child("flow"), flow);

  synth::ParticleImageOptions particles;
  synth::GranularSurfaceOptions granular;
  const ConfigNode image = node.Child("image");
  int width = 256, height = 256, bit_depth = 8, seed = 1;
  double noise = 0.02, bead_min = 6, bead_max = 6, diameter_px = 2.5, density = 0.05;
  image.Get("width", &width);
  image.Get("height", &height);
  image.Get("bit_depth", &bit_depth);
  image.Get("seed", &seed);
  image.Get("noise_std", &noise);
  image.Get("bead_diameter_min_px", &bead_min);
  image.Get("bead_diameter_max_px", &bead_max);
  image.Get("particle_diameter_px", &diameter_px);
  image.Get("particle_density_ppp", &density);
  config.CheckUnknownKeys();
  particles.width = granular.width = width;
  particles.height = granular.height = height;
  particles.bit_depth = granular.bit_depth = bit_depth;
  particles.noise_std = granular.noise_std = noise;
  particles.diameter_px = diameter_px;
  particles.density_ppp = density;
  granular.diameter_min_px = bead_min;
  granular.diameter_max_px = bead_max;

  const OutputFolderClaim claim(args.out, {args.common->config_path});
  for (int pair = 0; pair < pairs; ++pair) {
    particles.seed = granular.seed = static_cast<std::uint64_t>(seed + pair);
    const synth::ImagePair images = kind == "granular"
                                        ? synth::RenderGranularSurfacePair(granular, flow)
                                        : synth::RenderParticlePair(particles, flow);
    // A sequence with `ab` pairing: pair k is frames 2k and 2k+1.
    WriteImage(fmt::format("{}/frame_{:05d}.png", args.out, 2 * pair), images.a);
    WriteImage(fmt::format("{}/frame_{:05d}.png", args.out, 2 * pair + 1), images.b);
  }
  std::vector<std::vector<double>> rows;
  for (double y = 0; y <= height - 1; y += truth_step_px) {
    for (double x = 0; x <= width - 1; x += truth_step_px) {
      const Eigen::Vector2d d = flow.Displacement(x, y);
      rows.push_back({x, y, d.x(), d.y()});
    }
  }
  WriteCsv(args.out + "/truth.csv", {"x", "y", "u", "v"}, rows);
  WriteEffectiveConfig(config, args.out + "/render_piv");
  spdlog::info("wrote {} {} image pairs and truth.csv to {}", pairs, kind, args.out);
}

struct RenderTracersArgs {
  CommonOptions* common = nullptr;
  std::string rig;
  std::string out;
};

void RenderTracers(const RenderTracersArgs& args) {
  Config config = LoadConfig(*args.common);
  const auto rig = synth::LoadRig(args.rig);
  const ConfigNode node = config.Root().Child("render_tracers");
  synth::ChuteStreamOptions flow;
  synth::TracerSetOptions set;
  synth::TracerImageOptions image;
  const ConfigNode f = node.Child("flow");
  f.Get("radius_m", &flow.radius_m);
  f.Get("surface_height_m", &flow.surface_height_m);
  f.Get("surface_slope", &flow.surface_slope);
  f.Get("surface_speed_m_s", &flow.surface_speed_m_s);
  f.Get("drift_m_s", &flow.drift_m_s);
  const ConfigNode s = node.Child("tracers");
  s.Get("box_min", &set.box_min);
  s.Get("box_max", &set.box_max);
  s.Get("count", &set.tracers);
  s.Get("frames", &set.frames);
  s.Get("dt_s", &set.dt_s);
  int seed = 1;
  s.Get("seed", &seed);
  set.seed = static_cast<std::uint64_t>(seed);
  const ConfigNode im = node.Child("image");
  im.Get("sigma_px", &image.sigma_px);
  im.Get("peak", &image.peak);
  im.Get("background", &image.background);
  im.Get("noise_std", &image.noise_std);
  im.Get("bit_depth", &image.bit_depth);
  // world: chute (x across, y up, z downstream) or plate (X = x, Y = -z, Z = y: the frame of a
  // dot plate imaged at heights Z, in which `chutelab calibrate` fits the cameras).
  std::string world = "chute";
  node.Get("world", &world);
  if (world != "chute" && world != "plate") node.Fail("world", "must be chute or plate");
  config.CheckUnknownKeys();
  if (set.frames < 1) s.Fail("frames", "must be >= 1");

  auto tracks = synth::GenerateChuteTracers(flow, set);
  if (world == "plate") {
    for (auto& track : tracks) {
      for (auto& p : track.positions) p = Eigen::Vector3d(p.x(), -p.z(), p.y());
    }
  }
  const OutputFolderClaim claim(args.out, {args.common->config_path, args.rig});
  std::vector<std::vector<double>> truth_rows;
  for (const auto& track : tracks) {
    for (std::size_t k = 0; k < track.positions.size(); ++k) {
      const Eigen::Vector3d& p = track.positions[k];
      truth_rows.push_back({static_cast<double>(track.id),
                            static_cast<double>(track.first_frame + static_cast<std::int64_t>(k)),
                            p.x(), p.y(), p.z()});
    }
  }
  WriteCsv(args.out + "/truth_tracks.csv", {"id", "frame", "X", "Y", "Z"}, truth_rows, 12);
  for (std::size_t c = 0; c < rig.size(); ++c) {
    const auto& camera = rig[c].camera;
    const std::string folder = args.out + "/" + camera.name;
    MakeFolder(folder);
    std::vector<std::vector<double>> pixel_rows;
    for (int frame = 0; frame < set.frames; ++frame) {
      const synth::FrameTruth now = synth::TruthAtFrame(tracks, frame);
      const synth::RenderedFrame rendered = synth::RenderTracerFrame(
          camera, now.positions, now.ids, image, static_cast<std::uint64_t>(frame * 7919 + c));
      WriteImage(fmt::format("{}/{:05d}.png", folder, frame), rendered.image);
      for (std::size_t i = 0; i < now.ids.size(); ++i) {
        pixel_rows.push_back({static_cast<double>(frame), static_cast<double>(now.ids[i]),
                              rendered.pixel[i].x(), rendered.pixel[i].y(),
                              static_cast<double>(rendered.visible[i])});
      }
    }
    WriteCsv(folder + "_truth_pixels.csv", {"frame", "id", "x", "y", "visible"}, pixel_rows);
  }
  synth::SaveRig(rig, args.out + "/rig.yaml");
  WriteEffectiveConfig(config, args.out + "/render_tracers");
  spdlog::info("wrote {} frames for {} cameras ({} tracks) to {}", set.frames, rig.size(),
               tracks.size(), args.out);
}

struct RenderPlatesArgs {
  CommonOptions* common = nullptr;
  std::string rig;
  std::string out;
};

// Dot-plate images for every camera of a rig at several plate heights Z, the plate description
// that `chutelab calibrate --plate` reads, and the exact image position of every dot.
void RenderPlates(const RenderPlatesArgs& args) {
  Config config = LoadConfig(*args.common);
  const auto rig = synth::LoadRig(args.rig);
  const ConfigNode node = config.Root().Child("render_plates");
  synth::DotPlateGeometry plate;
  const ConfigNode g = node.Child("plate");
  g.Get("rows", &plate.rows);
  g.Get("cols", &plate.cols);
  g.Get("pitch_m", &plate.pitch_m);
  g.Get("dot_diameter_m", &plate.dot_diameter_m);
  std::vector<double> origin = {plate.origin.x(), plate.origin.y()};
  g.Get("origin", &origin);
  if (origin.size() != 2) g.Fail("origin", "must be [X, Y] in metres");
  plate.origin = {origin[0], origin[1]};
  std::vector<double> heights = {0.0, 0.01, 0.02, 0.03};
  node.Get("heights_m", &heights);
  if (heights.empty()) node.Fail("heights_m", "must list at least one plate height");
  synth::DotPlateRender render;
  const ConfigNode r = node.Child("image");
  r.Get("blur_sigma_px", &render.blur_sigma_px);
  r.Get("noise", &render.noise);
  r.Get("vignetting", &render.vignetting);
  r.Get("gradient", &render.gradient);
  r.Get("bit_depth", &render.bit_depth);
  config.CheckUnknownKeys();

  const OutputFolderClaim claim(args.out, {args.common->config_path, args.rig});
  std::vector<std::vector<double>> truth;
  for (std::size_t c = 0; c < rig.size(); ++c) {
    const auto& camera = rig[c].camera;
    MakeFolder(args.out + "/" + camera.name);
    for (std::size_t h = 0; h < heights.size(); ++h) {
      render.seed = static_cast<unsigned>(101 * c + h + 1);
      const synth::DotPlateImage image = synth::RenderDotPlate(camera, plate, heights[h], render);
      WriteImage(fmt::format("{}/{}/plate_{}.png", args.out, camera.name, h), image.image);
      for (const auto& dot : image.dots) {
        truth.push_back({static_cast<double>(c), static_cast<double>(h),
                         static_cast<double>(dot.row), static_cast<double>(dot.col), dot.world.x(),
                         dot.world.y(), dot.world.z(), dot.image.x(), dot.image.y(),
                         dot.visible ? 1.0 : 0.0});
      }
    }
  }
  WriteCsv(args.out + "/truth_dots.csv",
           {"camera", "plate", "row", "col", "X", "Y", "Z", "x", "y", "visible"}, truth, 12);
  // The plate as `chutelab calibrate --plate` reads it (docs/formats.md).
  std::ostringstream yaml;
  yaml << "# dot plate rendered by chutelab render plates\n"
       << fmt::format("rows: {}\ncols: {}\npitch_m: {}\ndot_diameter_m: {}\npolarity: dark\n",
                      plate.rows, plate.cols, plate.pitch_m, plate.dot_diameter_m)
       << fmt::format("reference: {{row: 0, col: 0, X: {}, Y: {}}}\nmarkers:\n", plate.origin.x(),
                      plate.origin.y());
  for (const auto& marker : plate.markers) {
    yaml << fmt::format("  - {{row: {}, col: {}, diameter_m: {}}}\n", marker.row, marker.col,
                        marker.diameter_m);
  }
  WriteFileAtomically(args.out + "/plate.yaml", yaml.str());
  std::string list;
  for (std::size_t h = 0; h < heights.size(); ++h) {
    list += fmt::format("{:.9g} plate_{}.png\n", heights[h], h);
  }
  WriteFileAtomically(args.out + "/heights.txt", list);
  synth::SaveRig(rig, args.out + "/rig.yaml");
  WriteEffectiveConfig(config, args.out + "/render_plates");
  spdlog::info("wrote {} plate images for {} cameras to {}", heights.size() * rig.size(),
               rig.size(), args.out);
}

struct RenderDemArgs {
  CommonOptions* common = nullptr;
  std::string run;
  std::string out;
};

// Chute (x, y, z) -> the PTV rig's world frame. `plate`: X = x, Y = -z, Z = y (the dot plate's
// frame, in which the PTV cameras are calibrated); `chute`: identity.
Eigen::Vector3d WorldFromChute(const Eigen::Vector3d& chute, bool plate) {
  return plate ? Eigen::Vector3d(chute.x(), -chute.z(), chute.y()) : chute;
}

// The DEM bed height (fields/bed_height [z, x]) as z, x, height, valid rows.
std::vector<std::vector<double>> DemBedHeight(const dem::RunFields& f) {
  std::vector<std::vector<double>> rows;
  for (std::size_t iz = 0; iz < f.z.size(); ++iz) {
    for (std::size_t ix = 0; ix < f.x.size(); ++ix) {
      const std::size_t k = iz * f.x.size() + ix;
      rows.push_back({f.z[iz], f.x[ix], f.bed_height_valid[k] ? f.bed_height[k] : 0.0,
                      static_cast<double>(f.bed_height_valid[k])});
    }
  }
  return rows;
}

void WriteBedTruth(const std::vector<std::vector<double>>& bed, const std::string& path) {
  WriteCsv(path, {"z", "x", "height", "valid"}, bed);
}

struct PivSettings {
  bool enabled = true;
  int pairs = 24;
  double dt_s = 2e-3;
  double first_time_s = -1;  // < 0: the last `pairs` snapshots
  double surface_y_m = -1;   // < 0: median DEM bed height near the centreline
  synth::SurfaceGridOptions grid;
  synth::SceneRenderOptions render;
  synth::RigCamera camera;
};

void RenderDemPiv(const H5File& file, const dem::RunInfo& run, const dem::RunTracers& tr,
                  const PivSettings& piv, const std::vector<std::vector<double>>& bed,
                  const std::string& out) {
  // Snapshots to use: `pairs` consecutive ones from first_time_s (or the last ones).
  std::vector<dem::SnapshotInfo> chosen;
  for (const auto& snap : run.snapshots) {
    if (snap.particles == 0) continue;
    if (piv.first_time_s >= 0 && snap.time_s < piv.first_time_s - 1e-9) continue;
    chosen.push_back(snap);
  }
  if (piv.first_time_s < 0 && static_cast<int>(chosen.size()) > piv.pairs) {
    chosen.erase(chosen.begin(), chosen.end() - piv.pairs);
  }
  if (static_cast<int>(chosen.size()) > piv.pairs) chosen.resize(piv.pairs);
  if (static_cast<int>(chosen.size()) < piv.pairs) {
    throw InputError(
        fmt::format("{}: {} snapshots with particles from t = {} s; render_dem.piv.pairs = {} "
                    "needs one per pair (lower it or set dem.run.snapshot_interval)",
                    file.path(), chosen.size(), piv.first_time_s, piv.pairs));
  }
  double surface_y = piv.surface_y_m;
  if (surface_y < 0) {
    std::vector<double> heights;
    for (const auto& row : bed) {
      if (row[3] > 0 && std::abs(row[1]) <= 0.01) heights.push_back(row[2]);
    }
    if (heights.empty()) {
      throw InputError(file.path() + ": no valid DEM bed height; set render_dem.piv.surface_y_m");
    }
    std::nth_element(heights.begin(), heights.begin() + heights.size() / 2, heights.end());
    surface_y = heights[heights.size() / 2];
  }
  const synth::PinholeCamera& camera = piv.camera.camera;
  const synth::ImageToChute map = synth::FitImageToChute(camera, surface_y);
  const synth::SceneRenderer renderer(camera, piv.render);
  synth::SurfaceTruth truth(camera.image_size, piv.grid);
  MakeFolder(out);
  std::vector<std::vector<double>> visible_rows;
  for (std::size_t k = 0; k < chosen.size(); ++k) {
    const std::vector<synth::Sphere> beads =
        synth::SpheresOf(dem::ReadSnapshot(file, chosen[k].name));
    const synth::PivPair pair =
        synth::RenderPivPair(renderer, beads, piv.dt_s, piv.render.seed + 2 * k);
    WriteImage(fmt::format("{}/frame_{:05d}.png", out, 2 * k), pair.a);
    WriteImage(fmt::format("{}/frame_{:05d}.png", out, 2 * k + 1), pair.b);
    truth.Add(pair);
    for (const auto& p : pair.visible) {
      visible_rows.push_back({static_cast<double>(k), static_cast<double>(p.id), p.pixel_a.x(),
                              p.pixel_a.y(), p.pixel_b.x(), p.pixel_b.y(),
                              static_cast<double>(p.visible_pixels)});
    }
  }
  WriteCsv(out + "/truth_visible.csv", {"pair", "id", "xa", "ya", "xb", "yb", "visible_px"},
           visible_rows, 7);
  std::vector<std::vector<double>> rows;
  double speed_sum = 0, weight_sum = 0;
  for (const auto& node : truth.Nodes()) {
    const double z = map.z_row.dot(Eigen::Vector3d(node.x_px, node.y_px, 1));
    const double x = map.x_row.dot(Eigen::Vector3d(node.x_px, node.y_px, 1));
    rows.push_back({node.x_px, node.y_px, node.u_px, node.v_px, z, x, node.velocity.z(),
                    node.velocity.x(), node.velocity.y(), node.weight,
                    static_cast<double>(node.beads)});
    speed_sum += node.weight * std::hypot(node.velocity.z(), node.velocity.x());
    weight_sum += node.weight;
  }
  WriteCsv(out + "/truth.csv",
           {"x", "y", "u", "v", "z_m", "x_m", "v_z", "v_x", "v_y", "weight", "beads"}, rows);
  WriteBedTruth(bed, out + "/truth_bed_height.csv");
  std::ostringstream yaml;
  yaml << "# PIV geometry of these frames (chutelab render dem). Image coordinates: origin at the\n"
          "# centre of the top-left pixel, x right, y down. Chute (z, x) in metres on the plane\n"
          "# y = surface_y_m:  z = a x_px + b y_px + c,  x = d x_px + e y_px + f.\n"
          "# Frames pair as ab: pair k = frames 2k, 2k+1, dt_s apart, centred on the DEM\n"
          "# snapshot at time snapshot_times_s[k].\n";
  yaml << fmt::format("px_per_m: {:.9g}\ndt_s: {:.9g}\nsurface_y_m: {:.9g}\n", map.px_per_m,
                      piv.dt_s, surface_y);
  yaml << fmt::format("image_size: [{}, {}]\n", camera.image_size.width, camera.image_size.height);
  yaml << fmt::format(
      "image_to_chute:\n  z: [{:.12g}, {:.12g}, {:.12g}]\n  x: [{:.12g}, {:.12g}, {:.12g}]\n",
      map.z_row.x(), map.z_row.y(), map.z_row.z(), map.x_row.x(), map.x_row.y(), map.x_row.z());
  yaml << fmt::format("affine_rms_m: {:.3g}\nsnapshot_times_s: [", map.rms_m);
  for (std::size_t k = 0; k < chosen.size(); ++k) {
    yaml << fmt::format("{}{:.6g}", k ? ", " : "", chosen[k].time_s);
  }
  yaml << "]\n";
  synth::SaveRig({piv.camera}, out + "/rig.yaml");
  spdlog::info(
      "render dem: {} PIV pairs ({}x{} px, {:.1f} px/mm, dt {} s, mean visible speed {:.3f} m/s) "
      "to {}",
      chosen.size(), camera.image_size.width, camera.image_size.height, map.px_per_m / 1000,
      piv.dt_s, weight_sum > 0 ? speed_sum / weight_sum : 0.0, out);

  // The straight-line pair model vs the DEM path, measured on tracers sampled finer than dt:
  // |p(t) - (p(t - dt/2) + p(t + dt/2)) / 2| ~ |a| dt^2 / 8.
  if (tr.id.size() > 2) {
    const double frame_dt = tr.time_s.size() > 1 ? std::abs(tr.time_s[1] - tr.time_s[0]) : 0;
    const int half = frame_dt > 0 ? static_cast<int>(std::lround(0.5 * piv.dt_s / frame_dt)) : 0;
    double sum2 = 0, worst = 0;
    std::int64_t n = 0;
    if (half >= 1 && std::abs(half * frame_dt - 0.5 * piv.dt_s) < 0.01 * piv.dt_s) {
      for (std::size_t i = half; i + half < tr.id.size(); ++i) {
        if (tr.id[i - half] != tr.id[i] || tr.id[i + half] != tr.id[i]) continue;
        if (tr.frame[i + half] - tr.frame[i - half] != 2 * half) continue;
        if (tr.time_s[i] < chosen.front().time_s - 1e-9) continue;
        if (!camera.Sees(tr.position[i])) continue;
        const double e =
            (tr.position[i] - 0.5 * (tr.position[i - half] + tr.position[i + half])).norm() *
            map.px_per_m;
        sum2 += e * e;
        worst = std::max(worst, e);
        ++n;
      }
    }
    if (n > 0) {
      spdlog::info(
          "render dem: straight-line pair model vs DEM tracer paths over dt: RMS {:.4f} px, "
          "max {:.4f} px ({} samples)",
          std::sqrt(sum2 / n), worst, n);
      yaml << fmt::format(
          "# measured: DEM path vs straight line over dt, RMS {:.4f} px, max {:.4f} px\n",
          std::sqrt(sum2 / n), worst);
    }
  }
  WriteFileAtomically(out + "/geometry.yaml", yaml.str());
}

struct PtvSettings {
  bool enabled = true;
  std::string rig;
  bool plate_world = true;
  int frames = 300;
  double first_time_s = -1;  // < 0: the last `frames` tracer frames
  double margin_px = 3;      // in_volume: seen by every camera this far inside the image
  synth::TracerImageOptions image;
};

void RenderDemPtv(const dem::RunTracers& tr, const PtvSettings& ptv,
                  const std::vector<std::vector<double>>& bed, const std::string& run_path,
                  const std::string& out) {
  const auto rig = synth::LoadRig(ptv.rig);
  if (tr.id.empty()) {
    throw InputError(run_path + ": no tracers/ (set dem.feed.tracer_fraction > 0)");
  }
  std::map<std::int64_t, double> frame_time;
  for (std::size_t i = 0; i < tr.id.size(); ++i) frame_time.emplace(tr.frame[i], tr.time_s[i]);
  std::vector<std::int64_t> frames;
  for (const auto& [frame, time] : frame_time) {
    if (ptv.first_time_s < 0 || time >= ptv.first_time_s - 1e-9) frames.push_back(frame);
  }
  if (ptv.first_time_s < 0 && static_cast<int>(frames.size()) > ptv.frames) {
    frames.erase(frames.begin(), frames.end() - ptv.frames);
  }
  if (static_cast<int>(frames.size()) > ptv.frames) frames.resize(ptv.frames);
  if (static_cast<int>(frames.size()) < ptv.frames) {
    throw InputError(fmt::format("{}: {} tracer frames available; render_dem.ptv.frames = {}",
                                 run_path, frames.size(), ptv.frames));
  }
  for (std::size_t k = 1; k < frames.size(); ++k) {
    if (frames[k] != frames[k - 1] + 1) {
      throw InputError(run_path + ": tracer frames are not consecutive in the chosen span");
    }
  }
  const std::int64_t first = frames.front();
  // Per output frame: the tracers' world positions.
  std::vector<synth::FrameTruth> per_frame(frames.size());
  std::vector<std::vector<double>> truth_rows;
  for (std::size_t i = 0; i < tr.id.size(); ++i) {
    const std::int64_t f = tr.frame[i] - first;
    if (f < 0 || f >= static_cast<std::int64_t>(frames.size())) continue;
    const Eigen::Vector3d w = WorldFromChute(tr.position[i], ptv.plate_world);
    // Tracers no camera sees are left out of the frames and the truth (they would only fill it).
    bool seen = false;
    for (const auto& cam : rig) seen = seen || cam.camera.Sees(w);
    if (!seen) continue;
    per_frame[static_cast<std::size_t>(f)].ids.push_back(tr.id[i]);
    per_frame[static_cast<std::size_t>(f)].positions.push_back(w);
    bool in_volume = true;
    for (const auto& cam : rig) in_volume = in_volume && cam.camera.Sees(w, ptv.margin_px);
    truth_rows.push_back({static_cast<double>(tr.id[i]), static_cast<double>(f), w.x(), w.y(),
                          w.z(), tr.time_s[i], in_volume ? 1.0 : 0.0});
  }
  MakeFolder(out);
  WriteCsv(out + "/truth_tracks.csv", {"id", "frame", "X", "Y", "Z", "time", "in_volume"},
           truth_rows, 12);
  WriteBedTruth(bed, out + "/truth_bed_height.csv");
  for (std::size_t c = 0; c < rig.size(); ++c) {
    const auto& camera = rig[c].camera;
    const std::string folder = out + "/" + camera.name;
    MakeFolder(folder);
    std::vector<std::vector<double>> pixel_rows;
    for (std::size_t f = 0; f < per_frame.size(); ++f) {
      const synth::FrameTruth& now = per_frame[f];
      const synth::RenderedFrame rendered = synth::RenderTracerFrame(
          camera, now.positions, now.ids, ptv.image, static_cast<std::uint64_t>(f * 7919 + c));
      WriteImage(fmt::format("{}/{:05d}.png", folder, f), rendered.image);
      for (std::size_t i = 0; i < now.ids.size(); ++i) {
        pixel_rows.push_back({static_cast<double>(f), static_cast<double>(now.ids[i]),
                              rendered.pixel[i].x(), rendered.pixel[i].y(),
                              static_cast<double>(rendered.visible[i])});
      }
    }
    WriteCsv(folder + "_truth_pixels.csv", {"frame", "id", "x", "y", "visible"}, pixel_rows);
  }
  synth::SaveRig(rig, out + "/rig.yaml");
  std::ostringstream info;
  const double frame_dt =
      frames.size() > 1 ? frame_time.at(frames[1]) - frame_time.at(frames[0]) : 0.0;
  info << "# PTV sequence rendered from a DEM run (chutelab render dem): frame f of every camera\n"
          "# is DEM tracer frame first_dem_frame + f. World frame of rig.yaml and "
          "truth_tracks.csv:\n"
       << (ptv.plate_world ? "# plate: X = chute x, Y = -chute z, Z = chute y.\nworld: plate\n"
                           : "# chute.\nworld: chute\n")
       << fmt::format("frames: {}\nfirst_dem_frame: {}\nfirst_time_s: {:.9g}\nframe_dt_s: {:.9g}\n",
                      frames.size(), first, frame_time.at(first), frame_dt);
  WriteFileAtomically(out + "/sequence.yaml", info.str());
  spdlog::info("render dem: {} PTV frames for {} cameras ({} tracer positions) to {}",
               frames.size(), rig.size(), truth_rows.size(), out);
}

void RenderDem(const RenderDemArgs& args) {
  Config config = LoadConfig(*args.common);
  const ConfigNode node = config.Root().Child("render_dem");
  PivSettings piv;
  const ConfigNode p = node.Child("piv");
  p.Get("enabled", &piv.enabled);
  p.Get("pairs", &piv.pairs);
  p.Get("dt_s", &piv.dt_s);
  p.Get("first_time_s", &piv.first_time_s);
  p.Get("surface_y_m", &piv.surface_y_m);
  const ConfigNode g = p.Child("truth_grid");
  g.Get("window_px", &piv.grid.window_px);
  g.Get("step_px", &piv.grid.step_px);
  std::string piv_rig;
  p.Get("rig", &piv_rig);
  // The default PIV camera: 1 m above the chute's centreline at z = 0, looking straight down,
  // image x downstream (+z) and image y across towards -x; 2 px per mm, 640 x 160 px.
  piv.camera.eye = {0, 1.0, 0};
  piv.camera.target = {0, 0.01, 0};
  piv.camera.up = {1, 0, 0};
  piv.camera.focal_px = 1980;
  piv.camera.camera = synth::PinholeCamera::LookAt(piv.camera.eye, piv.camera.target, piv.camera.up,
                                                   piv.camera.focal_px, cv::Size(640, 160));
  piv.camera.camera.name = "piv";
  piv.render.supersample = 3;
  piv.render.noise_sigma = 0.01;
  synth::ReadSceneRenderOptions(p.Child("render"), &piv.render);
  PtvSettings ptv;
  const ConfigNode t = node.Child("ptv");
  t.Get("enabled", &ptv.enabled);
  t.Get("rig", &ptv.rig);
  std::string world = "plate";
  t.Get("world", &world);
  if (world != "chute" && world != "plate") t.Fail("world", "must be chute or plate");
  ptv.plate_world = world == "plate";
  t.Get("frames", &ptv.frames);
  t.Get("first_time_s", &ptv.first_time_s);
  t.Get("margin_px", &ptv.margin_px);
  const ConfigNode im = t.Child("image");
  im.Get("sigma_px", &ptv.image.sigma_px);
  im.Get("peak", &ptv.image.peak);
  im.Get("background", &ptv.image.background);
  im.Get("noise_std", &ptv.image.noise_std);
  im.Get("bit_depth", &ptv.image.bit_depth);
  config.CheckUnknownKeys();
  if (!piv_rig.empty()) {
    const auto rig = synth::LoadRig(piv_rig);
    if (rig.empty()) p.Fail("rig", piv_rig + ": no camera");
    piv.camera = rig.front();
  }
  if (piv.pairs < 1) p.Fail("pairs", "must be >= 1");
  if (!(piv.dt_s > 0)) p.Fail("dt_s", "must be > 0");
  if (ptv.frames < 1) t.Fail("frames", "must be >= 1");
  if (ptv.enabled && ptv.rig.empty()) t.Fail("rig", "the PTV camera rig YAML is required");

  const H5File file = H5File::OpenReadOnly(args.run);
  const dem::RunInfo run = dem::ReadRunInfo(file);
  if (run.snapshots.empty()) throw InputError(args.run + ": not a DEM run (no snapshots)");
  const dem::RunTracers tracers = dem::ReadRunTracers(file);
  const auto bed = DemBedHeight(dem::ReadRunFields(file));
  const OutputFolderClaim claim(args.out, {args.common->config_path, args.run, piv_rig, ptv.rig});
  if (piv.enabled) RenderDemPiv(file, run, tracers, piv, bed, args.out + "/piv");
  if (ptv.enabled) RenderDemPtv(tracers, ptv, bed, args.run, args.out + "/ptv");
  WriteEffectiveConfig(config, args.out + "/render_dem");
}

void Setup(CLI::App* command) {
  CLI::App* plates = command->add_subcommand(
      "plates", "dot-plate images at several heights for every camera of a rig + exact dots");
  static RenderPlatesArgs plate_args;
  plate_args.common = &AddCommonOptions(plates);
  plates->add_option("--rig", plate_args.rig, "camera rig YAML")
      ->required()
      ->check(CLI::ExistingFile);
  plates->add_option("--out", plate_args.out, "output folder")->required();
  plates->callback([] { RenderPlates(plate_args); });

  command->require_subcommand(1);
  CLI::App* piv = command->add_subcommand("piv", "PIV image pairs of an analytic flow + truth.csv");
  static RenderPivArgs piv_args;
  piv_args.common = &AddCommonOptions(piv);
  piv->add_option("--out", piv_args.out, "output folder")->required();
  piv->callback([] { RenderPiv(piv_args); });

  CLI::App* tracers = command->add_subcommand(
      "tracers", "tracer frames of a chute-like stream for a camera rig + exact tracks");
  static RenderTracersArgs tracer_args;
  tracer_args.common = &AddCommonOptions(tracers);
  tracers->add_option("--rig", tracer_args.rig, "camera rig YAML")
      ->required()
      ->check(CLI::ExistingFile);
  tracers->add_option("--out", tracer_args.out, "output folder")->required();
  tracers->callback([] { RenderTracers(tracer_args); });

  CLI::App* dem = command->add_subcommand(
      "dem", "a DEM run as the lab's cameras record it: PIV pairs + PTV frames + truth");
  static RenderDemArgs dem_args;
  dem_args.common = &AddCommonOptions(dem);
  dem->add_option("--run", dem_args.run, "DEM run file of chutelab dem (HDF5)")
      ->required()
      ->check(CLI::ExistingFile);
  dem->add_option("--out", dem_args.out, "output folder (piv/ and ptv/ inside)")->required();
  dem->callback([] { RenderDem(dem_args); });
}

}  // namespace
}  // namespace chutelab::app

CHUTELAB_COMMAND("render", "synthetic recordings with exact truth (PIV pairs, tracer frames)",
                 chutelab::app::Setup);
