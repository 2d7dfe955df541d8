// 3D-PTV benchmark: three 1-megapixel cameras, 500 tracers per frame (the speed case),
// detection + correspondence + triangulation + tracking timed per stage on frames held in
// memory (rendering and file decoding excluded), plus the matching-tolerance sweep of yield and
// ghosts and the sub-pixel estimator comparison. Prints Markdown tables for RESULTS.md.
//
//   ptv_bench [frames=200] [repeats=3]
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>

#include "chutelab/ptv/correspondence.h"
#include "chutelab/ptv/detection.h"
#include "chutelab/ptv/settings.h"
#include "chutelab/ptv/tracking.h"
#include "ptv_test_util.h"

namespace {

using namespace chutelab;
using Clock = std::chrono::steady_clock;
double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

struct Scene {
  ptv::testing::Rig rig;
  std::vector<synth::TruthTrack> truth;
  std::vector<std::array<cv::Mat, 3>> frames;
};

Scene MakeScene(cv::Size size, int tracers, int frames, double focal, double sigma_px,
                double peak = 160) {
  const Eigen::Vector3d lo(-0.018, -0.018, -0.008), hi(0.018, 0.018, 0.008);
  Scene s;
  s.rig = ptv::testing::MakeRig(lo, hi, size, 0.3, focal);
  synth::TracerSetOptions set;
  set.box_min = lo;
  set.box_max = hi;
  set.tracers = tracers;
  set.frames = frames;
  synth::VortexOptions flow;
  flow.peak_speed_m_s = 0.8;
  s.truth = synth::GenerateVortexTracers(flow, set);
  synth::TracerImageOptions look;
  look.sigma_px = sigma_px;
  look.peak = peak;
  s.frames.resize(frames);
#pragma omp parallel for schedule(dynamic)
  for (int f = 0; f < frames; ++f) {
    const synth::FrameTruth now = synth::TruthAtFrame(s.truth, f);
    for (int c = 0; c < 3; ++c) {
      s.frames[f][c] =
          synth::RenderTracerFrame(s.rig.truth[c], now.positions, now.ids, look, f).image;
    }
  }
  return s;
}

struct Timing {
  double detect = 0, match = 0, track = 0, total = 0;
  std::int64_t particles3d = 0, tracks = 0;
};

// The RunPtv chunk loop on in-memory frames: detection over (frame, camera) tasks and matching
// over frames in parallel, tracking sequential.
Timing RunOnce(const Scene& s, const ptv::CorrespondenceOptions& co, int chunk,
               const ptv::DetectionOptions& det) {
  const ptv::Matcher matcher(s.rig.pointers(), co);
  ptv::TrackingOptions to;
  to.max_speed_m_s = 2.0;
  ptv::Tracker tracker(to);
  const int n = static_cast<int>(s.frames.size());
  std::vector<std::array<std::vector<ptv::Particle2D>, 3>> detected(chunk);
  std::vector<std::vector<ptv::Match3D>> matched(chunk);
  Timing t;
  const auto start = Clock::now();
  std::vector<ptv::Particle3D> parts;
  for (int first = 0; first < n; first += chunk) {
    const int m = std::min(chunk, n - first);
    const auto t0 = Clock::now();
#pragma omp parallel for schedule(dynamic, 1)
    for (int task = 0; task < 3 * m; ++task) {
      ptv::DetectParticles(s.frames[first + task / 3][task % 3], det, cv::Mat(), cv::Mat(),
                           &detected[task / 3][task % 3]);
    }
    const auto t1 = Clock::now();
#pragma omp parallel for schedule(dynamic, 1)
    for (int i = 0; i < m; ++i) {
      std::array<ptv::ForegroundView, 3> views;
      for (int c = 0; c < 3; ++c) views[c] = {&s.frames[first + i][c], nullptr, &det};
      matched[i] = matcher.Match(detected[i], nullptr, views);
    }
    const auto t2 = Clock::now();
    for (int i = 0; i < m; ++i) {
      parts.clear();
      for (const auto& mm : matched[i]) parts.push_back({mm.world, mm.residual_px});
      t.particles3d += static_cast<std::int64_t>(parts.size());
      tracker.AddFrame(first + i, parts);
      t.tracks += static_cast<std::int64_t>(tracker.TakeFinished().size());
    }
    const auto t3 = Clock::now();
    t.detect += Seconds(t0, t1);
    t.match += Seconds(t1, t2);
    t.track += Seconds(t2, t3);
  }
  tracker.Finish();
  t.tracks += static_cast<std::int64_t>(tracker.TakeFinished().size());
  t.total = Seconds(start, Clock::now());
  return t;
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

// Yield and ghosts of one frame set against the truth (0.3 mm association).
void Sweep(const char* label, cv::Size size, double ppp, double focal) {
  const int tracers = static_cast<int>(ppp * size.area() * 1.12);
  std::printf("\n%s (%dx%d, %.4f ppp target, 4 frames)\n\n", label, size.width, size.height, ppp);
  std::printf(
      "| tolerance_px | max_residual_px | pairs | shared | IPR passes | yield | ghosts | match "
      "ms/frame |\n");
  std::printf("|---|---|---|---|---|---|---|---|\n");
  const Scene s = MakeScene(size, tracers, 4, focal, 0.55);
  ptv::DetectionOptions det;
  det.background_level = 10;
  for (double tol : {0.3, 0.5, 0.8, 1.2}) {
    // Modes: triplets; + pairs; + pairs and shared images; + pairs with 3 IPR passes.
    for (int mode = 0; mode < 4; ++mode) {
      ptv::CorrespondenceOptions co;
      co.tolerance_px = tol;
      co.max_residual_px = 0.8 * tol;
      co.keep_pairs = mode >= 1;
      co.share_merged_images = mode == 2;
      co.ipr_passes = mode == 3 ? 3 : 0;
      const ptv::Matcher matcher(s.rig.pointers(), co);
      double good = 0, truth_n = 0, all = 0, ms = 0;
      for (int f = 0; f < 4; ++f) {
        const synth::FrameTruth now = synth::TruthAtFrame(s.truth, f);
        std::array<std::vector<ptv::Particle2D>, 3> d;
        std::array<ptv::ForegroundView, 3> views;
        for (int c = 0; c < 3; ++c) {
          d[c] = ptv::DetectParticles(s.frames[f][c], det);
          views[c] = {&s.frames[f][c], nullptr, &det};
        }
        const auto t0 = Clock::now();
        const auto matches = matcher.Match(d, nullptr, views);
        ms += 1e3 * Seconds(t0, Clock::now());
        std::vector<char> taken(now.positions.size(), 0);
        for (const auto& m : matches) {
          int best = -1;
          double bd = 3e-4;
          for (std::size_t i = 0; i < now.positions.size(); ++i) {
            const double dd = (now.positions[i] - m.world).norm();
            if (!taken[i] && dd < bd) {
              bd = dd;
              best = static_cast<int>(i);
            }
          }
          if (best >= 0) {
            taken[best] = 1;
            ++good;
          }
        }
        truth_n += static_cast<double>(now.positions.size());
        all += static_cast<double>(matches.size());
      }
      std::printf("| %.1f | %.2f | %s | %s | %d | %.4f | %.4f | %.1f |\n", tol, co.max_residual_px,
                  co.keep_pairs ? "yes" : "no", co.share_merged_images ? "yes" : "no",
                  co.ipr_passes, good / truth_n, all > 0 ? 1 - good / all : 0.0, ms / 4);
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  const int frames = argc > 1 ? std::atoi(argv[1]) : 200;
  const int repeats = argc > 2 ? std::atoi(argv[2]) : 3;
  const cv::Size mp(1024, 1024);
  std::printf("# ptv_bench: %d frames, 3 cameras %dx%d, 500 tracers/frame, %d threads\n", frames,
              mp.width, mp.height, omp_get_max_threads());
  // PTV_PEAK=320: every true peak at about 2x full scale (clipped; the flank-fit estimator).
  const double peak = std::getenv("PTV_PEAK") ? std::atof(std::getenv("PTV_PEAK")) : 160;
  const Scene s = MakeScene(mp, 500, frames, 6800, 0.55, peak);
  ptv::DetectionOptions fixed_det;
  fixed_det.background_level = 10;
  // Settings chosen from the data (what `chutelab ptv` does without --set), on 3 frames.
  ptv::DetectionOptions chosen_det;
  ptv::CorrespondenceOptions chosen_co;
  {
    ptv::SceneMeasurement m;
    std::vector<cv::Mat> all;
    std::vector<std::array<std::vector<ptv::Particle2D>, 3>> sample(3);
    for (int k = 0; k < 3; ++k) all.insert(all.end(), s.frames[k].begin(), s.frames[k].end());
    ptv::MeasureLevels(all, ptv::Polarity::kBright, &m);
    std::vector<ptv::ChosenSetting> log;
    for (int round = 0; round < 2; ++round) {
      log = ptv::ChooseDetection(m, {}, false, &chosen_det);
      for (int k = 0; k < 3; ++k) {
        for (int c = 0; c < 3; ++c) sample[k][c] = ptv::DetectParticles(s.frames[k][c], chosen_det);
      }
      ptv::MeasureDetections(sample, mp, &m);
    }
    ptv::MeasureMatching(s.rig.pointers(), sample, &m);
    ptv::ChooseMatching(m, {}, &chosen_co, &log);
    std::printf("measured: %s\n", m.BriefReport().c_str());
    for (const auto& c : log)
      std::printf("  chose %s = %s (%s)\n", c.key.c_str(), c.value.c_str(), c.why.c_str());
  }
  // Touching / merged-image handling, for measuring its cost (PTV_JOINT=0 PTV_SPLIT=0: off).
  for (ptv::DetectionOptions* d : {&fixed_det, &chosen_det}) {
    if (const char* v = std::getenv("PTV_JOINT")) d->joint_fit_px = std::atof(v);
    if (const char* v = std::getenv("PTV_SPLIT")) d->split_merged = std::atoi(v) != 0;
  }
  // Triplets only; with pairs; with pairs and 3 iterative-reconstruction passes; chosen.
  for (const int mode : {0, 1, 2, 3}) {
    const bool pairs = mode >= 1;
    ptv::CorrespondenceOptions co;
    co.keep_pairs = pairs;
    co.ipr_passes = mode == 2 ? 3 : 0;
    if (mode == 3) co = chosen_co;
    const ptv::DetectionOptions& detection = mode == 3 ? chosen_det : fixed_det;
    if (const char* passes = std::getenv("PTV_IPR_PASSES"); passes && mode == 2) {
      co.ipr_passes = std::atoi(passes);
    }
    // Ghost-control settings of iterative reconstruction, for measuring their cost.
    if (const char* v = std::getenv("PTV_IPR_FIRST_SCALE"))
      co.ipr_first_residual_scale = std::atof(v);
    if (const char* v = std::getenv("PTV_IPR_PAIRS_FROM")) co.ipr_pairs_from_pass = std::atoi(v);
    if (const char* v = std::getenv("PTV_IPR_OVERLAP")) co.ipr_prune_overlap_px = std::atof(v);
    if (const char* v = std::getenv("PTV_IPR_PAIR_INTENSITY")) {
      co.ipr_min_pair_intensity = std::atof(v);
    }
    if (const char* ls = std::getenv("PTV_LINE_SAMPLES")) co.line_samples = std::atoi(ls);
    std::vector<double> total, det, match, track;
    Timing last;
    for (int r = 0; r < repeats; ++r) {
      last = RunOnce(s, co, 16, detection);
      total.push_back(last.total);
      det.push_back(last.detect);
      match.push_back(last.match);
      track.push_back(last.track);
    }
    std::printf(
        "\n%skeep_pairs=%s tolerance_px=%.2f ipr_passes=%d: median of %d: %.1f frames/s (total "
        "%.3f s: detect "
        "%.3f, match+triangulate %.3f, track %.3f); %lld 3-D particles (%.1f/frame), %lld "
        "tracks\n",
        mode == 3 ? "chosen from the data: " : "", co.keep_pairs ? "true" : "false",
        co.tolerance_px, co.ipr_passes, repeats, frames / Median(total), Median(total), Median(det),
        Median(match), Median(track), static_cast<long long>(last.particles3d),
        static_cast<double>(last.particles3d) / frames, static_cast<long long>(last.tracks));
  }
  if (std::getenv("PTV_NO_SWEEP")) return 0;
  Sweep("Matching tolerance sweep, 0.005 ppp", cv::Size(256, 256), 0.005, 1700);
  Sweep("Matching tolerance sweep, 0.02 ppp", cv::Size(256, 256), 0.02, 1700);
  return 0;
}
