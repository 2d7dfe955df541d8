// `chutelab render piv | tracers | plates`: options and recordings (recordings.h).
#include "chutelab/synth/recordings.h"
#include "recordings_internal.h"

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <filesystem>

#include "chutelab/core/error.h"
#include "chutelab/core/frames.h"
#include "chutelab/core/image.h"
#include "chutelab/core/output.h"
#include "chutelab/core/progress.h"
#include "chutelab/core/text_table.h"

namespace chutelab::synth {

namespace {

void ReadFlow(const ConfigNode& node, AnalyticFlow* flow) {
  node.GetEnum("kind", &flow->kind, kFlowKindNames);
  for (const auto& [key, value] : {std::pair{"u_px", &flow->u_px},
                                   {"v_px", &flow->v_px},
                                   {"shear_rate", &flow->shear_rate},
                                   {"amplitude_px", &flow->amplitude_px},
                                   {"wavelength_px", &flow->wavelength_px},
                                   {"peak_px", &flow->peak_px},
                                   {"core_radius_px", &flow->core_radius_px},
                                   {"x0_px", &flow->x0_px},
                                   {"y0_px", &flow->y0_px},
                                   {"rms_px", &flow->rms_px},
                                   {"rms_gradient", &flow->rms_gradient}}) {
    node.Get(key, value);
  }
  node.Get("turbulence_seed", &flow->turbulence_seed);
  if (flow->kind == FlowKind::kTurbulent) {
    AnalyticFlow turbulent =
        AnalyticFlow::Turbulent(flow->rms_px, flow->rms_gradient, flow->turbulence_seed);
    turbulent.u_px = flow->u_px;
    turbulent.v_px = flow->v_px;
    *flow = std::move(turbulent);
  }
}

}  // namespace

namespace internal {

void MakeFolder(const std::string& path) {
  std::error_code error;
  std::filesystem::create_directories(path, error);
  if (error) throw IoError(fmt::format("{}: cannot create folder: {}", path, error.message()));
}

}  // namespace internal

Eigen::Vector3d WorldFromChute(const Eigen::Vector3d& chute, WorldFrame world) {
  return world == WorldFrame::kPlate ? PlateFromChute(chute) : chute;
}

void ReadTracerImageOptions(const ConfigNode& node, TracerImageOptions* image) {
  node.Get("sigma_px", &image->sigma_px);
  node.Get("peak", &image->peak);
  node.Get("background", &image->background);
  node.Get("noise_std", &image->noise_std);
  node.Get("bit_depth", &image->bit_depth);
}

AnalyticPivOptions::AnalyticPivOptions() : flow(AnalyticFlow::Shear(0.01, 128)) {
  flow.u_px = 3.0;
  flow.v_px = 0.5;
  particles.noise_std = granular.noise_std = 0.02;
}

AnalyticPivOptions AnalyticPivOptions::FromConfig(const ConfigNode& node) {
  AnalyticPivOptions o;
  node.GetEnum("kind", &o.kind, kSurfaceKindNames);
  node.Get("pairs", &o.pairs);
  node.Get("truth_step_px", &o.truth_step_px);
  if (o.pairs < 1) node.Fail("pairs", "must be >= 1");
  if (o.truth_step_px <= 0) node.Fail("truth_step_px", "must be > 0");
  ReadFlow(node.Child("flow"), &o.flow);
  const ConfigNode image = node.Child("image");
  image.Get("width", &o.particles.width);
  image.Get("height", &o.particles.height);
  image.Get("bit_depth", &o.particles.bit_depth);
  image.Get("seed", &o.seed);
  image.Get("noise_std", &o.particles.noise_std);
  image.Get("bead_diameter_min_px", &o.granular.diameter_min_px);
  image.Get("bead_diameter_max_px", &o.granular.diameter_max_px);
  image.Get("particle_diameter_px", &o.particles.diameter_px);
  image.Get("particle_density_ppp", &o.particles.density_ppp);
  image.Get("out_of_plane_loss", &o.particles.out_of_plane_loss);
  image.GetEnum("sheet", &o.particles.sheet, kSheetProfileNames);
  o.granular.width = o.particles.width;
  o.granular.height = o.particles.height;
  o.granular.bit_depth = o.particles.bit_depth;
  o.granular.noise_std = o.particles.noise_std;
  return o;
}

void RecordAnalyticPiv(const AnalyticPivOptions& options, const std::string& out) {
  ParticleImageOptions particles = options.particles;
  GranularSurfaceOptions granular = options.granular;
  for (int pair = 0; pair < options.pairs; ++pair) {
    ReportProgress({}, {"render piv", pair, options.pairs, ""});  // stops at SIGINT/SIGTERM
    particles.seed = granular.seed = static_cast<std::uint64_t>(options.seed + pair);
    const ImagePair images = options.kind == SurfaceKind::kGranular
                                 ? RenderGranularSurfacePair(granular, options.flow)
                                 : RenderParticlePair(particles, options.flow);
    WriteImage(fmt::format("{}/frame_{:05d}.png", out, 2 * pair), images.a);
    WriteImage(fmt::format("{}/frame_{:05d}.png", out, 2 * pair + 1), images.b);
  }
  std::vector<std::vector<double>> rows;
  for (double y = 0; y <= particles.height - 1; y += options.truth_step_px) {
    for (double x = 0; x <= particles.width - 1; x += options.truth_step_px) {
      const Eigen::Vector2d d = options.flow.Displacement(x, y);
      rows.push_back({x, y, d.x(), d.y()});
    }
  }
  WriteCsv(out + "/truth.csv", {"x", "y", "u", "v"}, rows);
}

TracerRecordingOptions TracerRecordingOptions::FromConfig(const ConfigNode& node) {
  TracerRecordingOptions o;
  const ConfigNode f = node.Child("flow");
  for (const auto& [key, value] : {std::pair{"radius_m", &o.flow.radius_m},
                                   {"surface_height_m", &o.flow.surface_height_m},
                                   {"surface_slope", &o.flow.surface_slope},
                                   {"surface_speed_m_s", &o.flow.surface_speed_m_s},
                                   {"drift_m_s", &o.flow.drift_m_s}}) {
    f.Get(key, value);
  }
  const ConfigNode s = node.Child("tracers");
  s.Get("box_min", &o.set.box_min);
  s.Get("box_max", &o.set.box_max);
  s.Get("count", &o.set.tracers);
  s.Get("frames", &o.set.frames);
  s.Get("dt_s", &o.set.dt_s);
  int seed = 1;
  s.Get("seed", &seed);
  o.set.seed = static_cast<std::uint64_t>(seed);
  ReadTracerImageOptions(node.Child("image"), &o.image);
  node.GetEnum("world", &o.world, kWorldFrameNames);
  if (o.set.frames < 1) s.Fail("frames", "must be >= 1");
  return o;
}

void WriteTracerSequence(const std::vector<RigCamera>& rig, const std::vector<FrameTruth>& frames,
                         const TracerImageOptions& image, const std::string& out) {
  for (std::size_t c = 0; c < rig.size(); ++c) {
    const PinholeCamera& camera = rig[c].camera;
    const std::string folder = out + "/" + camera.name;
    internal::MakeFolder(folder);
    std::vector<std::vector<double>> pixel_rows;
    for (std::size_t f = 0; f < frames.size(); ++f) {
      ReportProgress({}, {"render tracers", static_cast<std::int64_t>(f),
                          static_cast<std::int64_t>(frames.size()), ""});
      const FrameTruth& now = frames[f];
      const RenderedFrame rendered = RenderTracerFrame(camera, now.positions, now.ids, image,
                                                       static_cast<std::uint64_t>(f * 7919 + c));
      WriteImage(fmt::format("{}/{:05d}.png", folder, f), rendered.image);
      for (std::size_t i = 0; i < now.ids.size(); ++i) {
        pixel_rows.push_back({static_cast<double>(f), static_cast<double>(now.ids[i]),
                              rendered.pixel[i].x(), rendered.pixel[i].y(),
                              static_cast<double>(rendered.visible[i])});
      }
    }
    WriteCsv(folder + "_truth_pixels.csv", {"frame", "id", "x", "y", "visible"}, pixel_rows);
  }
}

void RecordTracers(const TracerRecordingOptions& options, const std::vector<RigCamera>& rig,
                   const std::string& out) {
  auto tracks = GenerateChuteTracers(options.flow, options.set);
  for (auto& track : tracks) {
    for (auto& p : track.positions) p = WorldFromChute(p, options.world);
  }
  std::vector<std::vector<double>> truth_rows;
  for (const auto& track : tracks) {
    for (std::size_t k = 0; k < track.positions.size(); ++k) {
      const Eigen::Vector3d& p = track.positions[k];
      truth_rows.push_back({static_cast<double>(track.id),
                            static_cast<double>(track.first_frame + static_cast<std::int64_t>(k)),
                            p.x(), p.y(), p.z()});
    }
  }
  WriteCsv(out + "/truth_tracks.csv", {"id", "frame", "X", "Y", "Z"}, truth_rows, 12);
  std::vector<FrameTruth> frames;
  for (int frame = 0; frame < options.set.frames; ++frame) {
    frames.push_back(TruthAtFrame(tracks, frame));
  }
  WriteTracerSequence(rig, frames, options.image, out);
  SaveRig(rig, out + "/rig.yaml");
}

PlateRecordingOptions PlateRecordingOptions::FromConfig(const ConfigNode& node) {
  PlateRecordingOptions o;
  const ConfigNode g = node.Child("plate");
  g.Get("rows", &o.plate.rows);
  g.Get("cols", &o.plate.cols);
  g.Get("pitch_m", &o.plate.pitch_m);
  g.Get("dot_diameter_m", &o.plate.dot_diameter_m);
  std::vector<double> origin = {o.plate.origin.x(), o.plate.origin.y()};
  g.Get("origin", &origin);
  if (origin.size() != 2) g.Fail("origin", "must be [X, Y] in metres");
  o.plate.origin = {origin[0], origin[1]};
  node.Get("heights_m", &o.heights_m);
  if (o.heights_m.empty()) node.Fail("heights_m", "must list at least one plate height");
  const ConfigNode r = node.Child("image");
  r.Get("blur_sigma_px", &o.render.blur_sigma_px);
  r.Get("noise", &o.render.noise);
  r.Get("vignetting", &o.render.vignetting);
  r.Get("gradient", &o.render.gradient);
  r.Get("bit_depth", &o.render.bit_depth);
  return o;
}

void WritePlateYaml(const DotPlateGeometry& plate, const std::string& path) {
  // Shortest round-trip text for every number (yaml-cpp would write 17 digits).
  auto num = [](double v) { return fmt::format("{}", v); };
  YAML::Emitter e;
  e << YAML::Comment("dot plate rendered by chutelab render plates") << YAML::BeginMap;
  e << YAML::Key << "rows" << YAML::Value << plate.rows;
  e << YAML::Key << "cols" << YAML::Value << plate.cols;
  e << YAML::Key << "pitch_m" << YAML::Value << num(plate.pitch_m);
  e << YAML::Key << "dot_diameter_m" << YAML::Value << num(plate.dot_diameter_m);
  e << YAML::Key << "polarity" << YAML::Value << "dark";
  e << YAML::Key << "reference" << YAML::Value << YAML::Flow << YAML::BeginMap;
  e << YAML::Key << "row" << YAML::Value << 0 << YAML::Key << "col" << YAML::Value << 0;
  e << YAML::Key << "X" << YAML::Value << num(plate.origin.x());
  e << YAML::Key << "Y" << YAML::Value << num(plate.origin.y()) << YAML::EndMap;
  e << YAML::Key << "markers" << YAML::Value << YAML::BeginSeq;
  for (const DotPlateMarker& m : plate.markers) {
    e << YAML::Flow << YAML::BeginMap << YAML::Key << "row" << YAML::Value << m.row;
    e << YAML::Key << "col" << YAML::Value << m.col;
    e << YAML::Key << "diameter_m" << YAML::Value << num(m.diameter_m) << YAML::EndMap;
  }
  e << YAML::EndSeq << YAML::EndMap;
  WriteFileAtomically(path, std::string(e.c_str()) + "\n");
}

void RecordPlates(const PlateRecordingOptions& options, const std::vector<RigCamera>& rig,
                  const std::string& out) {
  DotPlateRender render = options.render;
  const std::vector<double>& heights = options.heights_m;
  std::vector<std::vector<double>> truth;
  for (std::size_t c = 0; c < rig.size(); ++c) {
    const PinholeCamera& camera = rig[c].camera;
    internal::MakeFolder(out + "/" + camera.name);
    for (std::size_t h = 0; h < heights.size(); ++h) {
      ReportProgress({}, {"render plates", static_cast<std::int64_t>(h),
                          static_cast<std::int64_t>(heights.size()), ""});
      render.seed = static_cast<unsigned>(101 * c + h + 1);
      const DotPlateImage image = RenderDotPlate(camera, options.plate, heights[h], render);
      WriteImage(fmt::format("{}/{}/plate_{}.png", out, camera.name, h), image.image);
      for (const auto& dot : image.dots) {
        truth.push_back({static_cast<double>(c), static_cast<double>(h),
                         static_cast<double>(dot.row), static_cast<double>(dot.col), dot.world.x(),
                         dot.world.y(), dot.world.z(), dot.image.x(), dot.image.y(),
                         dot.visible ? 1.0 : 0.0});
      }
    }
  }
  WriteCsv(out + "/truth_dots.csv",
           {"camera", "plate", "row", "col", "X", "Y", "Z", "x", "y", "visible"}, truth, 12);
  WritePlateYaml(options.plate, out + "/plate.yaml");
  std::string list;
  for (std::size_t h = 0; h < heights.size(); ++h) {
    list += fmt::format("{:.9g} plate_{}.png\n", heights[h], h);
  }
  WriteFileAtomically(out + "/heights.txt", list);
  SaveRig(rig, out + "/rig.yaml");
}

}  // namespace chutelab::synth
