// `chutelab render dem`: a DEM run as the lab's cameras record it (recordings.h).
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <set>
#include <sstream>

#include "chutelab/core/error.h"
#include "chutelab/core/image.h"
#include "chutelab/core/output.h"
#include "chutelab/core/progress.h"
#include "chutelab/core/text_table.h"
#include "chutelab/dem/run_file.h"
#include "chutelab/dem/scene.h"
#include "chutelab/synth/piv_geometry.h"
#include "chutelab/synth/recordings.h"
#include "recordings_internal.h"

namespace chutelab::synth {

namespace {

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

std::string RecordDemPiv(const H5File& file, const dem::RunInfo& run, const dem::RunTracers& tr,
                         const DemPivRecordingOptions& piv,
                         const std::vector<std::vector<double>>& bed, const std::string& out) {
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
  const PinholeCamera& camera = piv.camera.camera;
  const ChuteFromImage map = FitChuteFromImage(camera, surface_y);
  const SceneRenderer renderer(camera, piv.render);
  SurfaceTruth truth(camera.image_size, piv.grid);
  internal::MakeFolder(out);
  std::vector<std::vector<double>> visible_rows;
  for (std::size_t k = 0; k < chosen.size(); ++k) {
    ReportProgress({}, {"render dem: piv pairs", static_cast<std::int64_t>(k),
                        static_cast<std::int64_t>(chosen.size()), ""});
    const std::vector<Sphere> beads = SpheresOf(dem::ReadSnapshot(file, chosen[k].name));
    const PivPair pair = RenderPivPair(renderer, beads, piv.dt_s, piv.render.seed + 2 * k);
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
  PivGeometry geometry;
  geometry.px_per_m = map.px_per_m;
  geometry.dt_s = piv.dt_s;
  geometry.surface_y_m = surface_y;
  geometry.image_size = {camera.image_size.width, camera.image_size.height};
  for (int k = 0; k < 3; ++k) {
    geometry.z_from_px[k] = map.z_row[k];
    geometry.x_from_px[k] = map.x_row[k];
  }
  geometry.affine_rms_m = map.rms_m;
  for (const auto& snap : chosen) geometry.snapshot_times_s.push_back(snap.time_s);
  SaveRig({piv.camera}, out + "/rig.yaml");
  std::string report = fmt::format(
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
      report += fmt::format(
          "\nrender dem: straight-line pair model vs DEM tracer paths over dt: RMS {:.4f} px, "
          "max {:.4f} px ({} samples)",
          std::sqrt(sum2 / n), worst, n);
      geometry.path_rms_max_px = std::array<double, 2>{std::sqrt(sum2 / n), worst};
    }
  }
  WritePivGeometry(geometry, out + "/geometry.yaml");
  return report;
}

std::string RecordDemPtv(const dem::RunTracers& tr, const DemPtvRecordingOptions& ptv,
                         const std::vector<std::vector<double>>& bed, const std::string& run_path,
                         const std::string& out) {
  const auto rig = LoadRig(ptv.rig);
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
  std::vector<FrameTruth> per_frame(frames.size());
  std::vector<std::vector<double>> truth_rows;
  for (std::size_t i = 0; i < tr.id.size(); ++i) {
    const std::int64_t f = tr.frame[i] - first;
    if (f < 0 || f >= static_cast<std::int64_t>(frames.size())) continue;
    const Eigen::Vector3d w =
        ptv.world == WorldFrame::kPlate
            ? WorldFromChute(tr.position[i] - Eigen::Vector3d(0, 0, ptv.plate_z_m), ptv.world)
            : tr.position[i];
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
  internal::MakeFolder(out);
  WriteCsv(out + "/truth_tracks.csv", {"id", "frame", "X", "Y", "Z", "time", "in_volume"},
           truth_rows, 12);
  WriteBedTruth(bed, out + "/truth_bed_height.csv");
  WriteTracerSequence(rig, per_frame, ptv.image, out);
  SaveRig(rig, out + "/rig.yaml");
  std::ostringstream info;
  const double frame_dt =
      frames.size() > 1 ? frame_time.at(frames[1]) - frame_time.at(frames[0]) : 0.0;
  info << "# PTV sequence rendered from a DEM run (chutelab render dem): frame f of every camera\n"
          "# is DEM tracer frame first_dem_frame + f. World frame of rig.yaml and "
          "truth_tracks.csv:\n"
       << (ptv.world == WorldFrame::kPlate
               ? fmt::format("# plate: X = chute x, Y = -(chute z - plate_z_m), Z = chute y.\n"
                             "world: plate\nplate_z_m: {:.9g}\n",
                             ptv.plate_z_m)
               : "# chute.\nworld: chute\n")
       << fmt::format("frames: {}\nfirst_dem_frame: {}\nfirst_time_s: {:.9g}\nframe_dt_s: {:.9g}\n",
                      frames.size(), first, frame_time.at(first), frame_dt);
  WriteFileAtomically(out + "/sequence.yaml", info.str());
  return fmt::format("render dem: {} PTV frames for {} cameras ({} tracer positions) to {}",
                     frames.size(), rig.size(), truth_rows.size(), out);
}

// A camera of the rig (world = the rig's frame) as a camera of the chute frame, so that the
// renderer's chute wall and light stay where they are: camera = R world + t with world =
// A (chute - o) for the plate frame.
PinholeCamera InChuteFrame(const PinholeCamera& camera, WorldFrame world, double plate_z_m) {
  if (world == WorldFrame::kChute) return camera;
  Eigen::Matrix3d plate_from_chute;
  plate_from_chute << 1, 0, 0, 0, 0, -1, 0, 1, 0;
  PinholeCamera chute = camera;
  chute.rotation_camera_from_world = camera.rotation_camera_from_world * plate_from_chute;
  chute.translation_camera_from_world =
      camera.translation_camera_from_world -
      chute.rotation_camera_from_world * Eigen::Vector3d(0, 0, plate_z_m);
  return chute;
}

std::string RecordDemBeads(const H5File& file, const dem::RunInfo& run,
                           const dem::RunTracers& tracers, const DemBeadRecordingOptions& options,
                           const std::vector<std::vector<double>>& bed, const std::string& run_path,
                           const std::string& out) {
  if (run.views.empty()) {
    throw InputError(run_path + ": no views/ to render every bead from (set dem.run.view)");
  }
  if (tracers.id.empty() && !(options.tracer_fraction > 0)) {
    throw InputError(run_path +
                     ": no tracers/ (set dem.feed.tracer_fraction > 0, or "
                     "render_dem.beads.tracer_fraction)");
  }
  if (static_cast<int>(run.views.size()) < options.frames) {
    throw InputError(fmt::format("{}: {} view frames; render_dem.beads.frames = {}", run_path,
                                 run.views.size(), options.frames));
  }
  const std::set<std::int64_t> tracer_ids(tracers.id.begin(), tracers.id.end());
  dem::FeedOptions every;
  every.tracer_fraction = options.tracer_fraction;
  auto is_tracer = [&](std::int64_t id) {
    return options.tracer_fraction > 0 ? every.IsTracer(id) : tracer_ids.count(id) > 0;
  };
  const auto rig = LoadRig(options.rig);
  std::vector<SceneRenderer> renderers;
  for (const RigCamera& cam : rig) {
    renderers.emplace_back(InChuteFrame(cam.camera, options.world, options.plate_z_m),
                           options.render);
    internal::MakeFolder(out + "/" + cam.camera.name);
  }
  std::vector<std::string> columns{"id", "frame", "X", "Y", "Z", "time"};
  for (const RigCamera& cam : rig) columns.push_back("share_" + cam.camera.name);
  std::vector<std::vector<double>> truth_rows;
  const double t0 = run.views.front().time_s;
  double diameter = 0;
  for (int f = 0; f < options.frames; ++f) {
    ReportProgress({}, {"render dem: bead frames", f, options.frames, ""});
    const dem::Snapshot view =
        dem::ReadSnapshot(file, run.views[static_cast<std::size_t>(f)].name, "views");
    std::vector<Sphere> beads = SpheresOf(view);
    for (Sphere& bead : beads) bead.tracer = is_tracer(bead.id);
    if (!beads.empty()) diameter = 2 * beads.front().radius;
    std::map<std::int64_t, std::vector<double>> share;  // per tracer, per camera
    for (std::size_t c = 0; c < rig.size(); ++c) {
      std::vector<VisibleSphere> visible;
      const cv::Mat image = renderers[c].Render(
          beads, &visible, options.render.seed + static_cast<std::uint64_t>(f * 7919 + c));
      const std::string path = fmt::format("{}/{}/{:05d}.png", out, rig[c].camera.name, f);
      if (image.channels() == 3) {
        WriteColourImage(path, image);
      } else {
        WriteImage(path, image);  // a Bayer mosaic
      }
      for (const VisibleSphere& v : visible) {
        if (!v.tracer) continue;
        auto& row = share[v.id];
        row.resize(rig.size(), 0.0);
        row[c] = v.visible_share;
      }
    }
    for (const Sphere& bead : beads) {
      if (!bead.tracer) continue;
      const auto it = share.find(bead.id);
      std::vector<double> shares =
          it == share.end() ? std::vector<double>(rig.size(), 0.0) : it->second;
      if (std::all_of(shares.begin(), shares.end(), [](double s) { return s == 0; })) continue;
      const Eigen::Vector3d w =
          options.world == WorldFrame::kPlate
              ? WorldFromChute(bead.centre - Eigen::Vector3d(0, 0, options.plate_z_m),
                               options.world)
              : bead.centre;
      std::vector<double> row{
          static_cast<double>(bead.id), static_cast<double>(f), w.x(), w.y(), w.z(), view.time_s};
      row.insert(row.end(), shares.begin(), shares.end());
      truth_rows.push_back(std::move(row));
    }
  }
  WriteCsv(out + "/truth_tracks.csv", columns, truth_rows, 12);
  WriteBedTruth(bed, out + "/truth_bed_height.csv");
  SaveRig(rig, out + "/rig.yaml");
  const double frame_dt = run.views.size() > 1 ? run.views[1].time_s - t0 : 0.0;
  const Eigen::Vector3d& bulk = options.render.bead_rgb;
  const Eigen::Vector3d& tracer = options.render.tracer_rgb;
  std::ostringstream info;
  info << "# Every bead of a DEM run's view frames, rendered in colour (chutelab render dem): "
          "frame f of every\n# camera is view frame f. World frame of rig.yaml and "
          "truth_tracks.csv (share_<camera>: the\n# share of the tracer's disc the camera sees):\n"
       << (options.world == WorldFrame::kPlate
               ? fmt::format("world: plate\nplate_z_m: {:.9g}\n", options.plate_z_m)
               : "world: chute\n")
       << fmt::format(
              "frames: {}\nfirst_time_s: {:.9g}\nframe_dt_s: {:.9g}\nbead_diameter_m: {:.9g}\n"
              "bead_rgb: [{:.6g}, {:.6g}, {:.6g}]\ntracer_rgb: [{:.6g}, {:.6g}, {:.6g}]\n"
              "bayer: {}\n",
              options.frames, t0, frame_dt, diameter, bulk.x(), bulk.y(), bulk.z(), tracer.x(),
              tracer.y(), tracer.z(), EnumToString(kBayerPatternNames, options.render.bayer));
  WriteFileAtomically(out + "/sequence.yaml", info.str());
  return fmt::format("render dem: {} bead frames for {} cameras ({} tracer positions) to {}",
                     options.frames, rig.size(), truth_rows.size(), out);
}

}  // namespace

DemBeadRecordingOptions::DemBeadRecordingOptions() {
  render.colour = true;
  render.noise_sigma = 0.01;
  render.supersample = 2;
}

DemPivRecordingOptions::DemPivRecordingOptions() {
  // 1 m above the chute's centreline at z = 0, looking straight down, image x downstream (+z)
  // and image y across towards -x; 2 px per mm, 640 x 160 px.
  camera.eye = {0, 1.0, 0};
  camera.target = {0, 0.01, 0};
  camera.up = {1, 0, 0};
  camera.focal_px = 1980;
  camera.camera = PinholeCamera::LookAt(camera.eye, camera.target, camera.up, camera.focal_px,
                                        cv::Size(640, 160));
  camera.camera.name = "piv";
  render.supersample = 3;
  render.noise_sigma = 0.01;
}

DemRecordingOptions DemRecordingOptions::FromConfig(const ConfigNode& node) {
  DemRecordingOptions o;
  DemPivRecordingOptions& piv = o.piv;
  const ConfigNode p = node.Child("piv");
  p.Get("enabled", &piv.enabled);
  p.Get("pairs", &piv.pairs);
  p.Get("dt_s", &piv.dt_s);
  p.Get("first_time_s", &piv.first_time_s);
  p.Get("surface_y_m", &piv.surface_y_m);
  const ConfigNode g = p.Child("truth_grid");
  g.Get("window_px", &piv.grid.window_px);
  g.Get("step_px", &piv.grid.step_px);
  p.Get("rig", &piv.rig);
  ReadSceneRenderOptions(p.Child("render"), &piv.render);
  if (piv.render.colour) p.Child("render").Fail("colour", "PIV images are grey (one channel)");
  DemPtvRecordingOptions& ptv = o.ptv;
  const ConfigNode t = node.Child("ptv");
  t.Get("enabled", &ptv.enabled);
  t.Get("rig", &ptv.rig);
  t.GetEnum("world", &ptv.world, kWorldFrameNames);
  t.Get("plate_z_m", &ptv.plate_z_m);
  t.Get("frames", &ptv.frames);
  t.Get("first_time_s", &ptv.first_time_s);
  t.Get("margin_px", &ptv.margin_px);
  ReadTracerImageOptions(t.Child("image"), &ptv.image);
  DemBeadRecordingOptions& beads = o.beads;
  const ConfigNode b = node.Child("beads");
  b.Get("enabled", &beads.enabled);
  b.Get("rig", &beads.rig);
  b.GetEnum("world", &beads.world, kWorldFrameNames);
  b.Get("plate_z_m", &beads.plate_z_m);
  b.Get("frames", &beads.frames);
  b.Get("tracer_fraction", &beads.tracer_fraction);
  if (!(beads.tracer_fraction >= 0 && beads.tracer_fraction <= 1)) {
    b.Fail("tracer_fraction", "must be in [0, 1]");
  }
  ReadSceneRenderOptions(b.Child("render"), &beads.render);
  if (beads.frames < 1) b.Fail("frames", "must be >= 1");
  if (!std::isfinite(beads.plate_z_m)) b.Fail("plate_z_m", "must be finite");
  if (beads.enabled && beads.rig.empty()) b.Fail("rig", "the PTV camera rig YAML is required");
  if (!piv.rig.empty()) {
    const auto rig = LoadRig(piv.rig);
    if (rig.empty()) p.Fail("rig", piv.rig + ": no camera");
    piv.camera = rig.front();
  }
  if (piv.pairs < 1) p.Fail("pairs", "must be >= 1");
  if (!(piv.dt_s > 0)) p.Fail("dt_s", "must be > 0");
  if (ptv.frames < 1) t.Fail("frames", "must be >= 1");
  if (!std::isfinite(ptv.plate_z_m)) t.Fail("plate_z_m", "must be finite");
  if (ptv.enabled && ptv.rig.empty()) t.Fail("rig", "the PTV camera rig YAML is required");
  return o;
}

std::vector<std::string> RecordDem(const DemRecordingOptions& options, const std::string& run_path,
                                   const std::string& out) {
  const H5File file = H5File::OpenReadOnly(run_path);
  const dem::RunInfo run = dem::ReadRunInfo(file);
  if (run.snapshots.empty()) throw InputError(run_path + ": not a DEM run (no snapshots)");
  const dem::RunTracers tracers = dem::ReadRunTracers(file);
  const auto bed = DemBedHeight(dem::ReadRunFields(file));
  std::vector<std::string> report;
  if (options.piv.enabled) {
    report.push_back(RecordDemPiv(file, run, tracers, options.piv, bed, out + "/piv"));
  }
  if (options.ptv.enabled) {
    report.push_back(RecordDemPtv(tracers, options.ptv, bed, run_path, out + "/ptv"));
  }
  if (options.beads.enabled) {
    report.push_back(
        RecordDemBeads(file, run, tracers, options.beads, bed, run_path, out + "/beads"));
  }
  return report;
}

}  // namespace chutelab::synth
