// Scoring of `chutelab ptv` with its defaults (settings chosen from the data, no --set) on the
// issue-14 recording (issue_scene.h) against the exact truth: yield, ghosts, position RMS
// against the propagated centroid noise, track completeness. Shared by
// tests/ptv/defaults_test.cpp (a short sequence with the issue's bounds) and
// bench/ptv/ptv_issue_bench.cpp (the issue's full 30-frame sequence, printed as a table).
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <tuple>

#include "chutelab/calibration/camera_model.h"
#include "chutelab/core/hdf5.h"
#include "chutelab/ptv/pipeline.h"
#include "chutelab/ptv/tracks_io.h"
#include "issue_scene.h"

namespace chutelab::ptv::testing {

inline constexpr double kMatchM = 1.5e-4;  // the issue's association radius (about 1.3 px)

struct Figures {
  double yield = 0, ghosts = 0, rms_m = 0, expected_m = 0, complete = 0;
  double wrong_links = 0;  // of the links between two points that both match a tracer, the
                           // share joining two different tracers
  double centre_noise_px = 0;
  std::int64_t pairs = 0, particles = 0;
  PtvSummary summary;
};

// Writes the scene to a temporary folder, runs RunPtv with auto_settings, scores it (printed
// with `name`) and removes the folder.
inline Figures RunDefaults(const IssueSceneOptions& scene_options, const std::string& name) {
  namespace fs = std::filesystem;
  const std::string dir = (fs::temp_directory_path() /
                           ("chutelab_ptv14_" + name + "_" + std::to_string(scene_options.frames)))
                              .string();
  const IssueScene scene = WriteIssueScene(dir, scene_options);
  std::vector<PtvCamera> cameras(3);
  for (int c = 0; c < 3; ++c) {
    cameras[c].file = dir + "/cam" + std::to_string(c + 1) + ".yaml";
    cameras[c].model = scene.models[c].get();
    cameras[c].frames =
        ImageSequence::FromPattern(dir + "/cam" + std::to_string(c + 1) + "/%05d.tif");
  }
  PtvOptions options;
  options.auto_settings = true;  // what the command does when nothing is --set
  Figures fig;
  {
    TrackWriter writer(dir + "/tracks.h5", "");
    fig.summary = RunPtv(cameras, options, &writer);
    writer.Finish(Provenance{"ptv_tracks", "", {}}, options.tracking.dt_s);
  }
  std::printf("%s: %s\n", name.c_str(), fig.summary.measured.BriefReport().c_str());
  for (const ChosenSetting& s : fig.summary.chosen) {
    std::printf("  chose %s = %s (%s)\n", s.key.c_str(), s.value.c_str(), s.why.c_str());
  }
  std::printf("  %s\n", fig.summary.BriefReport().c_str());
  fig.pairs = fig.summary.correspondence.pairs;
  // Raw 3-D particles per frame against the truth: nearest pairs first, each used once.
  H5File file = H5File::OpenReadOnly(dir + "/tracks.h5");
  const auto frame = file.Read<std::int64_t>("particles/frame").data;
  const auto x = file.Read<double>("particles/X").data, y = file.Read<double>("particles/Y").data,
             z = file.Read<double>("particles/Z").data;
  const auto seen_by = file.Read<std::int32_t>("particles/cameras").data;
  std::map<std::int64_t, std::vector<Eigen::Vector3d>> measured;
  std::map<std::int64_t, std::vector<int>> cameras_of;
  for (std::size_t i = 0; i < frame.size(); ++i) {
    measured[frame[i]].emplace_back(x[i], y[i], z[i]);
    cameras_of[frame[i]].push_back(seen_by[i]);
  }
  std::array<double, 4> sq_by{}, n_by{}, ghosts_by{};
  std::vector<double> errors;
  std::vector<const calibration::CameraModel*> models;
  for (const auto& m : scene.models) models.push_back(m.get());
  std::int64_t truth_n = 0, good = 0, all = 0;
  double sq = 0, cov_trace = 0;
  for (int f = 0; f < scene_options.frames; ++f) {
    const synth::FrameTruth now = synth::TruthAtFrame(scene.tracks, f);
    const auto& ours = measured[f];
    std::vector<std::tuple<double, int, int>> near;
    for (std::size_t i = 0; i < ours.size(); ++i) {
      for (std::size_t k = 0; k < now.positions.size(); ++k) {
        const double d = (ours[i] - now.positions[k]).norm();
        if (d < kMatchM) near.emplace_back(d, static_cast<int>(i), static_cast<int>(k));
      }
    }
    std::sort(near.begin(), near.end());
    std::vector<char> used_ours(ours.size(), 0), used_truth(now.positions.size(), 0);
    for (const auto& [d, i, k] : near) {
      if (used_ours[i] || used_truth[k]) continue;
      used_ours[i] = used_truth[k] = 1;
      ++good;
      sq += d * d;
      errors.push_back(d);
      const int seen = cameras_of[f][i];
      sq_by[seen] += d * d;
      ++n_by[seen];
      std::array<Eigen::Vector2d, 3> px;
      for (int c = 0; c < 3; ++c) px[c] = scene.truth[c].Project(now.positions[k]);
      if (seen == 3) {
        cov_trace += calibration::Triangulate(models, px).covariance.trace();
      } else {
        // A pair: which two cameras is not stored; the mean over the three pairs.
        for (int leave = 0; leave < 3; ++leave) {
          std::vector<const calibration::CameraModel*> two;
          std::vector<Eigen::Vector2d> two_px;
          for (int c = 0; c < 3; ++c) {
            if (c == leave) continue;
            two.push_back(models[c]);
            two_px.push_back(px[c]);
          }
          cov_trace += calibration::Triangulate(two, two_px).covariance.trace() / 3;
        }
      }
    }
    for (std::size_t i = 0; i < ours.size(); ++i) ghosts_by[cameras_of[f][i]] += !used_ours[i];
    truth_n += static_cast<std::int64_t>(now.positions.size());
    all += static_cast<std::int64_t>(ours.size());
  }
  fig.particles = all;
  fig.yield = static_cast<double>(good) / truth_n;
  fig.ghosts = all > 0 ? 1.0 - static_cast<double>(good) / all : 0;
  fig.rms_m = std::sqrt(sq / std::max<std::int64_t>(good, 1));
  std::sort(errors.begin(), errors.end());
  if (!errors.empty()) {
    std::printf(
        "  position error: triplets rms %.1f um (%g), pairs rms %.1f um (%g); p50 %.1f, "
        "p95 %.1f, p99 %.1f, max %.1f um; ghosts %g triplets, %g pairs\n",
        1e6 * std::sqrt(sq_by[3] / std::max(n_by[3], 1.0)), n_by[3],
        1e6 * std::sqrt(sq_by[2] / std::max(n_by[2], 1.0)), n_by[2],
        1e6 * errors[errors.size() / 2], 1e6 * errors[errors.size() * 95 / 100],
        1e6 * errors[errors.size() * 99 / 100], 1e6 * errors.back(), ghosts_by[3], ghosts_by[2]);
  }
  // Centroid noise: RMS per axis of the 2-D centres (every detection within 0.5 px of a true
  // image, as in correspondence_test) against the exact projections, with the detection
  // options the run used.
  double c_sq = 0;
  int c_n = 0;
  for (int f = 0; f < scene_options.frames; f += 10) {
    const synth::FrameTruth now = synth::TruthAtFrame(scene.tracks, f);
    for (int c = 0; c < 3; ++c) {
      const cv::Mat image = cameras[c].frames.Read(f);
      const auto found = DetectParticles(image, fig.summary.used.detection);
      std::vector<Eigen::Vector2d> px;
      for (const auto& p : now.positions) px.push_back(scene.truth[c].Project(p));
      for (std::size_t k = 0; k < px.size(); ++k) {
        for (const Particle2D& p : found) {
          const double d2 = (Eigen::Vector2d(p.x, p.y) - px[k]).squaredNorm();
          if (d2 < 0.25) {
            c_sq += d2 / 2;
            ++c_n;
          }
        }
      }
    }
  }
  fig.centre_noise_px = std::sqrt(c_sq / std::max(c_n, 1));
  fig.expected_m = fig.centre_noise_px * std::sqrt(cov_trace / std::max<std::int64_t>(good, 1));
  // Tracks: the share of true tracks longer than 10 frames recovered over >= 90 % of their
  // length by one measured track (points associated to the truth within kMatchM).
  const TrackSet set = ReadTracks(dir + "/tracks.h5");
  std::map<std::int64_t, int> best_cover;
  std::int64_t links = 0, wrong = 0;
  for (const auto& [begin, end] : set.ranges) {
    std::map<std::int64_t, int> count;
    std::int64_t previous = -1;
    for (std::size_t i = begin; i < end; ++i) {
      const synth::FrameTruth now = synth::TruthAtFrame(scene.tracks, set.frame[i]);
      std::int64_t id = -1;
      double best = kMatchM;
      for (std::size_t k = 0; k < now.ids.size(); ++k) {
        const double d = (now.positions[k] - Eigen::Vector3d(set.x[i], set.y[i], set.z[i])).norm();
        if (d < best) {
          best = d;
          id = now.ids[k];
        }
      }
      if (id >= 0) ++count[id];
      if (id >= 0 && previous >= 0) {
        ++links;
        wrong += id != previous;
      }
      previous = id;
    }
    for (const auto& [id, n] : count) best_cover[id] = std::max(best_cover[id], n);
  }
  int long_truth = 0, recovered = 0;
  for (const auto& t : scene.tracks) {
    if (t.positions.size() <= 10) continue;
    ++long_truth;
    recovered += best_cover[t.id] >= 0.9 * static_cast<double>(t.positions.size());
  }
  fig.complete = static_cast<double>(recovered) / std::max(long_truth, 1);
  fig.wrong_links =
      static_cast<double>(wrong) / static_cast<double>(std::max<std::int64_t>(links, 1));
  std::printf(
      "  %s: yield %.4f, ghosts %.4f, position RMS %.1f um (propagated centroid noise %.1f um: "
      "2-D %.4f px; ratio %.2f), %lld pairs, true tracks >= 90 %% complete %.3f of %d, wrong "
      "links %.4f\n",
      name.c_str(), fig.yield, fig.ghosts, 1e6 * fig.rms_m, 1e6 * fig.expected_m,
      fig.centre_noise_px, fig.rms_m / fig.expected_m, static_cast<long long>(fig.pairs),
      fig.complete, long_truth, fig.wrong_links);
  if (scene_options.keep_files) {
    std::printf("  frames and cameras kept in %s\n", dir.c_str());
  } else {
    fs::remove_all(dir);
  }
  return fig;
}

}  // namespace chutelab::ptv::testing
