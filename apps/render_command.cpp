// chutelab render: synthetic recordings with exact truth.
//   chutelab render piv --out DIR [--config render.yaml]      PIV image pairs + truth.csv
//   chutelab render tracers --rig rig.yaml --out DIR          3-camera tracer frames + truth
//   chutelab render plates --rig rig.yaml --out DIR           dot plates at several heights
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <filesystem>
#include <fstream>

#include "chutelab/core/error.h"
#include "chutelab/core/image.h"
#include "chutelab/core/text_table.h"
#include "chutelab/synth/dot_plate.h"
#include "chutelab/synth/particle_images.h"
#include "chutelab/synth/rig.h"
#include "chutelab/synth/tracers.h"
#include "command.h"

namespace chutelab::app {
namespace {

namespace fs = std::filesystem;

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

  MakeFolder(args.out);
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
  MakeFolder(args.out);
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

  MakeFolder(args.out);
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
  std::ofstream yaml(args.out + "/plate.yaml");
  yaml << "# dot plate rendered by chutelab render plates\n"
       << fmt::format("rows: {}\ncols: {}\npitch_m: {}\ndot_diameter_m: {}\npolarity: dark\n",
                      plate.rows, plate.cols, plate.pitch_m, plate.dot_diameter_m)
       << fmt::format("reference: {{row: 0, col: 0, X: {}, Y: {}}}\nmarkers:\n", plate.origin.x(),
                      plate.origin.y());
  for (const auto& marker : plate.markers) {
    yaml << fmt::format("  - {{row: {}, col: {}, diameter_m: {}}}\n", marker.row, marker.col,
                        marker.diameter_m);
  }
  std::ofstream list(args.out + "/heights.txt");
  for (std::size_t h = 0; h < heights.size(); ++h) {
    list << fmt::format("{:.9g} plate_{}.png\n", heights[h], h);
  }
  synth::SaveRig(rig, args.out + "/rig.yaml");
  WriteEffectiveConfig(config, args.out + "/render_plates");
  spdlog::info("wrote {} plate images for {} cameras to {}", heights.size() * rig.size(),
               rig.size(), args.out);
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
}

}  // namespace
}  // namespace chutelab::app

CHUTELAB_COMMAND("render", "synthetic recordings with exact truth (PIV pairs, tracer frames)",
                 chutelab::app::Setup);
