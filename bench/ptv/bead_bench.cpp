// Coloured tracer beads at the speed case (issue 29): three 1-megapixel RGB cameras over
// a packed bed of 3 mm beads with about 300 tracers in view. Times what a frame costs once the
// colours are fitted: tracer detection per camera, matching, sphere fits; reports the 3-D error
// and the blob-centroid baseline beside it. Frames are held in memory (rendering and decoding
// excluded). Prints Markdown for RESULTS.md.
//
//   bead_bench [repeats=5]
//   bead_bench --write DIR FRAMES: the same scene as a recording for `chutelab ptv` (cam1.yaml ..
//     cam3.yaml, camK/NNNNN.png and camK/NNNNN.ppm, uncompressed; each frame its own noise), to
//     time the whole command with decoding
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <string>

#include "bead_scene.h"
#include "chutelab/ptv/beads.h"
#include "chutelab/ptv/correspondence.h"
#include "ptv_test_util.h"

namespace {

using namespace chutelab;
using Clock = std::chrono::steady_clock;
double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

// Binary PPM (P6): RGB bytes as stored, no compression.
void WritePpm(const std::string& path, const cv::Mat& bgr) {
  std::ofstream out(path, std::ios::binary);
  out << "P6\n" << bgr.cols << " " << bgr.rows << "\n255\n";
  std::vector<char> row(static_cast<std::size_t>(3 * bgr.cols));
  for (int y = 0; y < bgr.rows; ++y) {
    const std::uint8_t* in = bgr.ptr<std::uint8_t>(y);
    for (int x = 0; x < bgr.cols; ++x) {
      for (int c = 0; c < 3; ++c)
        row[static_cast<std::size_t>(3 * x + c)] = static_cast<char>(in[3 * x + 2 - c]);
    }
    out.write(row.data(), static_cast<std::streamsize>(row.size()));
  }
  if (!out) {
    std::fprintf(stderr, "cannot write %s\n", path.c_str());
    std::exit(2);
  }
}

struct Frame3D {
  std::vector<ptv::SphereFit> spheres;
  std::vector<Eigen::Vector3d> centroids;
};

}  // namespace

int main(int argc, char** argv) {
  const bool write = argc > 3 && std::string(argv[1]) == "--write";
  const int repeats = write ? 0 : argc > 1 ? std::atoi(argv[1]) : 5;
  constexpr double kRadius = 0.5 * ptv::testing::kBeadDiameter;
  double top_z = 0;
  // 1024 x 1024 px at 0.3 m with f = 1700 px sees about 180 mm; the bed fills it.
  const std::vector<synth::Sphere> beads = ptv::testing::PackedBed(0.08, 0.8, 0.095, 2, 11, &top_z);
  const Eigen::Vector3d lo(-0.1, -0.1, 0), hi(0.1, 0.1, top_z + 0.003);
  const ptv::testing::Rig rig = ptv::testing::MakeRig(lo, hi, {1024, 1024}, 0.3, 1700);
  if (write) {
    const std::string dir = argv[2];
    const int count = std::atoi(argv[3]);
    synth::SceneRenderOptions look = ptv::testing::LabLook();
    look.supersample = 2;
    for (int c = 0; c < 3; ++c) {
      const std::string cam = dir + "/cam" + std::to_string(c + 1);
      std::filesystem::create_directories(cam);
      calibration::SaveCameraModel(*rig.models[c], cam + ".yaml");
    }
#pragma omp parallel for schedule(dynamic, 1)
    for (int task = 0; task < 3 * count; ++task) {
      const int c = task % 3, f = task / 3;
      const cv::Mat frame =
          synth::SceneRenderer(rig.truth[c], look).Render(beads, nullptr, 1000 * f + 5 + c);
      char name[64];
      std::snprintf(name, sizeof(name), "/cam%d/%05d", c + 1, f);
      WriteColourImage(dir + name + ".png", frame);
      WritePpm(dir + name + ".ppm", frame);
    }
    std::printf("wrote %d frames of 3 cameras to %s\n", count, dir.c_str());
    return 0;
  }
  const auto render_start = Clock::now();
  std::vector<cv::Mat> frames(3);
  std::vector<std::vector<synth::VisibleSphere>> seen(3);
  synth::SceneRenderOptions look = ptv::testing::LabLook();
  look.supersample = 2;
  for (int c = 0; c < 3; ++c) {
    frames[c] = synth::SceneRenderer(rig.truth[c], look).Render(beads, &seen[c], 5 + c);
  }
  int tracers_in_view = 0;
  for (const auto& v : seen[0]) tracers_in_view += v.tracer && v.visible_share >= 0.5 ? 1 : 0;
  std::printf("scene: %zu beads, %d tracers at least half seen by cam1, render %.1f s\n\n",
              beads.size(), tracers_in_view, Seconds(render_start, Clock::now()));

  const auto fit_start = Clock::now();
  const ptv::BeadColours colours = ptv::FitBeadColours(frames, {});
  std::printf("colours (once per recording, %.3f s): %s\n\n", Seconds(fit_start, Clock::now()),
              colours.Describe().c_str());

  const ptv::Matcher matcher(rig.pointers(), [] {
    ptv::CorrespondenceOptions o;
    o.tolerance_px = 1.5;
    o.max_residual_px = 1.5;
    return o;
  }());
  const auto cameras = rig.pointers();
  // As `chutelab ptv` does: the tracer images' radius measured once per camera.
  std::vector<ptv::BeadDetectionOptions> detection(3);
  for (int c = 0; c < 3; ++c) {
    ptv::BeadDetectionStats stats;
    ptv::DetectTracerBeads(frames[c], colours, {}, &stats);
    detection[c].min_radius_px = 0.85 * stats.radius_px;
    detection[c].max_radius_px = 1.15 * stats.radius_px;
  }
  std::vector<double> detect_s, match_s, fit_s, total_s, cpu_s;
  // Per 1-MP image (the three cameras' mean): the detection's stages in thread CPU time.
  std::vector<double> signal_s, edges_s, circles_s, centroids_s;
  std::vector<std::vector<ptv::BeadImage>> found(3);
  std::vector<ptv::BeadDetectionStats> stage(3);
  Frame3D result;
  for (int r = 0; r < repeats; ++r) {
    const std::clock_t cpu0 = std::clock();
    const auto t0 = Clock::now();
#pragma omp parallel for schedule(dynamic, 1)
    for (int c = 0; c < 3; ++c) {
      found[c] = ptv::DetectTracerBeads(frames[c], colours, detection[c], &stage[c]);
    }
    const auto t1 = Clock::now();
    signal_s.push_back((stage[0].signal_s + stage[1].signal_s + stage[2].signal_s) / 3);
    edges_s.push_back((stage[0].edges_s + stage[1].edges_s + stage[2].edges_s) / 3);
    circles_s.push_back((stage[0].circles_s + stage[1].circles_s + stage[2].circles_s) / 3);
    centroids_s.push_back((stage[0].centroids_s + stage[1].centroids_s + stage[2].centroids_s) / 3);
    std::vector<std::vector<ptv::Particle2D>> particles(3);
    for (int c = 0; c < 3; ++c) {
      for (const auto& bead : found[c]) {
        ptv::Particle2D p;
        p.x = static_cast<float>(bead.centre.x());
        p.y = static_cast<float>(bead.centre.y());
        p.peak = p.intensity = bead.peak;
        p.area_px = 9;
        particles[c].push_back(p);
      }
    }
    const std::vector<ptv::Match3D> matches = matcher.Match(particles);
    const auto t2 = Clock::now();
    result.spheres.assign(matches.size(), {});
    result.centroids.assign(matches.size(), Eigen::Vector3d::Zero());
#pragma omp parallel for schedule(dynamic, 16)
    for (std::size_t m = 0; m < matches.size(); ++m) {
      std::vector<std::vector<Eigen::Vector2d>> outlines(3);
      std::vector<Eigen::Vector2d> centroids;
      std::vector<const calibration::CameraModel*> used;
      for (std::size_t c = 0; c < 3; ++c) {
        if (matches[m].particle[c] < 0) continue;
        const ptv::BeadImage& bead = found[c][static_cast<std::size_t>(matches[m].particle[c])];
        outlines[c] = bead.outline;
        centroids.push_back(bead.blob_centroid);
        used.push_back(cameras[c]);
      }
      result.spheres[m] = ptv::FitSphereCentre(cameras, outlines, kRadius, matches[m].world, 0);
      result.centroids[m] = calibration::Triangulate(used, centroids).world;
    }
    const auto t3 = Clock::now();
    detect_s.push_back(Seconds(t0, t1));
    match_s.push_back(Seconds(t1, t2));
    fit_s.push_back(Seconds(t2, t3));
    total_s.push_back(Seconds(t0, t3));
    cpu_s.push_back(static_cast<double>(std::clock() - cpu0) / CLOCKS_PER_SEC);
  }
  auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
  };
  // Accuracy against the nearest tracer.
  double sq = 0, centroid_sq = 0, bias = 0, centroid_bias = 0;
  int n = 0, ghosts = 0;
  for (std::size_t m = 0; m < result.spheres.size(); ++m) {
    double nearest = 1e9;
    const synth::Sphere* on = nullptr;
    for (const auto& bead : beads) {
      const double d = (bead.centre - result.spheres[m].centre).norm();
      if (bead.tracer && d < nearest) {
        nearest = d;
        on = &bead;
      }
    }
    if (nearest > kRadius) {
      ++ghosts;
      continue;
    }
    ++n;
    sq += (result.spheres[m].centre - on->centre).squaredNorm();
    centroid_sq += (result.centroids[m] - on->centre).squaredNorm();
    bias += result.spheres[m].centre.z() - on->centre.z();
    centroid_bias += result.centroids[m].z() - on->centre.z();
  }
  std::printf(
      "| threads | detect ms (3 cameras) | match ms | sphere fits ms | frame ms | frames/s | CPU "
      "ms a frame | 3-D points | ghosts | sphere RMS / bias z (mm) | centroid RMS / bias z (mm) "
      "|\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|\n");
  std::printf(
      "| %d | %.1f | %.1f | %.1f | %.1f | %.1f | %.1f | %zu | %d | %.3f / %+.3f | %.3f / %+.3f "
      "|\n",
      omp_get_max_threads(), 1e3 * median(detect_s), 1e3 * median(match_s), 1e3 * median(fit_s),
      1e3 * median(total_s), 1 / median(total_s), 1e3 * median(cpu_s), result.spheres.size(),
      ghosts, 1e3 * std::sqrt(sq / n), 1e3 * bias / n, 1e3 * std::sqrt(centroid_sq / n),
      1e3 * centroid_bias / n);
  std::printf(
      "\nPer 1-MP image, thread CPU ms (median of %d): signal, noise and blobs %.2f | outline "
      "points %.2f | circles %.2f | blob centroids %.2f; per frame: match %.2f, sphere fits %.2f "
      "(wall)\n",
      repeats, 1e3 * median(signal_s), 1e3 * median(edges_s), 1e3 * median(circles_s),
      1e3 * median(centroids_s), 1e3 * median(match_s), 1e3 * median(fit_s));
  // On a shared machine the least of the repeats is the steadier figure.
  auto least = [](const std::vector<double>& v) { return *std::min_element(v.begin(), v.end()); };
  std::printf(
      "Least of %d: signal, noise and blobs %.2f | outline points %.2f | circles %.2f | blob "
      "centroids %.2f; per frame: match %.2f, sphere fits %.2f (wall), CPU %.1f\n",
      repeats, 1e3 * least(signal_s), 1e3 * least(edges_s), 1e3 * least(circles_s),
      1e3 * least(centroids_s), 1e3 * least(match_s), 1e3 * least(fit_s), 1e3 * least(cpu_s));
  return 0;
}
