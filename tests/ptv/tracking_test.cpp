#include "chutelab/ptv/tracking.h"

#include <gtest/gtest.h>

#include <map>
#include <random>

#include "chutelab/core/error.h"
#include "chutelab/synth/tracers.h"

namespace chutelab::ptv {
namespace {

struct TrackScore {
  double completeness = 0;  // true tracks > 10 frames recovered over >= 90 % of their length
  double wrong_links = 0;   // links joining two different true particles / all links
  int long_truth = 0;
  std::int64_t links = 0;
};

// Runs the tracker on truth positions (with Gaussian noise, optionally dropping points) and
// scores it; the truth id of each input point is known from its index.
TrackScore RunAndScore(const std::vector<synth::TruthTrack>& truth, int frames,
                       const TrackingOptions& options, double noise_m, double drop_fraction,
                       std::uint64_t seed = 3) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0, noise_m);
  std::uniform_real_distribution<double> u(0, 1);
  Tracker tracker(options);
  std::vector<std::vector<std::int64_t>> ids(frames);
  for (int f = 0; f < frames; ++f) {
    const synth::FrameTruth now = synth::TruthAtFrame(truth, f);
    std::vector<Particle3D> particles;
    for (std::size_t i = 0; i < now.ids.size(); ++i) {
      if (u(rng) < drop_fraction) continue;
      Particle3D p;
      p.position = now.positions[i] + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
      particles.push_back(p);
      ids[f].push_back(now.ids[i]);
    }
    // Shuffle so the order carries no identity.
    std::vector<std::size_t> order(particles.size());
    for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
    std::shuffle(order.begin(), order.end(), rng);
    std::vector<Particle3D> shuffled;
    std::vector<std::int64_t> shuffled_ids;
    for (std::size_t i : order) {
      shuffled.push_back(particles[i]);
      shuffled_ids.push_back(ids[f][i]);
    }
    ids[f] = shuffled_ids;
    tracker.AddFrame(f, shuffled);
  }
  tracker.Finish();
  const std::vector<Track> tracks = tracker.TakeFinished();
  TrackScore s;
  std::map<std::int64_t, int> best_cover;  // truth id -> most points of it in one output track
  for (const Track& t : tracks) {
    std::map<std::int64_t, int> count;
    for (std::size_t k = 0; k < t.points.size(); ++k) {
      const std::int64_t id = ids[t.points[k].frame][t.points[k].point_index];
      ++count[id];
      if (k > 0) {
        ++s.links;
        const std::int64_t prev = ids[t.points[k - 1].frame][t.points[k - 1].point_index];
        if (prev != id) s.wrong_links += 1;
      }
    }
    for (const auto& [id, n] : count) best_cover[id] = std::max(best_cover[id], n);
  }
  s.wrong_links = s.links ? s.wrong_links / s.links : 0;
  int recovered = 0;
  for (const synth::TruthTrack& t : truth) {
    if (t.positions.size() <= 10) continue;
    ++s.long_truth;
    if (best_cover[t.id] >= 0.9 * t.positions.size()) ++recovered;
  }
  s.completeness = s.long_truth ? static_cast<double>(recovered) / s.long_truth : 1;
  return s;
}

TrackingOptions ChuteTracking() {
  TrackingOptions o;
  o.dt_s = 1.0 / 2000;
  o.max_speed_m_s = 2.0;  // 1 mm per frame for starts
  return o;
}

// The bounds: >= 95 % of true tracks longer than 10 frames recovered over >= 90 % of
// their length, <= 1 % wrong links; dense chute stream, 10 um noise, 2 % of points missing.
TEST(Tracking, ChuteStreamCompletenessAndWrongLinks) {
  synth::TracerSetOptions set;
  set.box_min = {-0.02, 0.0, -0.02};
  set.box_max = {0.02, 0.03, 0.02};
  set.tracers = 1500;
  set.frames = 60;
  const auto truth = synth::GenerateChuteTracers(synth::ChuteStreamOptions{}, set);
  const TrackScore s = RunAndScore(truth, set.frames, ChuteTracking(), 10e-6, 0.02);
  std::printf("chute: %d long true tracks, completeness %.4f, wrong links %.5f of %lld\n",
              s.long_truth, s.completeness, s.wrong_links, static_cast<long long>(s.links));
  EXPECT_GT(s.long_truth, 500);
  EXPECT_GE(s.completeness, 0.95);
  EXPECT_LE(s.wrong_links, 0.01);
}

TEST(Tracking, VortexCompletenessAndWrongLinks) {
  synth::TracerSetOptions set;
  set.box_min = {-0.01, -0.015, -0.015};
  set.box_max = {0.01, 0.015, 0.015};
  set.tracers = 1000;
  set.frames = 60;
  synth::VortexOptions flow;
  flow.peak_speed_m_s = 1.0;
  const auto truth = synth::GenerateVortexTracers(flow, set);
  const TrackScore s = RunAndScore(truth, set.frames, ChuteTracking(), 10e-6, 0.02);
  std::printf("vortex: %d long true tracks, completeness %.4f, wrong links %.5f of %lld\n",
              s.long_truth, s.completeness, s.wrong_links, static_cast<long long>(s.links));
  EXPECT_GE(s.completeness, 0.95);
  EXPECT_LE(s.wrong_links, 0.01);
}

// The four-frame criterion resolves dense, fast flow better than nearest-neighbour linking.
TEST(Tracking, FourFrameBeatsNearestNeighbourWhenDense) {
  synth::TracerSetOptions set;
  set.box_min = {-0.01, 0.0, -0.01};
  set.box_max = {0.01, 0.02, 0.01};
  set.tracers = 2500;
  set.frames = 40;
  synth::ChuteStreamOptions flow;
  flow.surface_speed_m_s = 1.5;
  const auto truth = synth::GenerateChuteTracers(flow, set);
  TrackingOptions four = ChuteTracking();
  TrackingOptions nearest = four;
  nearest.criterion = LinkCriterion::kNearestNeighbour;
  const TrackScore a = RunAndScore(truth, set.frames, four, 10e-6, 0.0);
  const TrackScore b = RunAndScore(truth, set.frames, nearest, 10e-6, 0.0);
  std::printf("dense: four-frame wrong %.5f complete %.4f; nearest wrong %.5f complete %.4f\n",
              a.wrong_links, a.completeness, b.wrong_links, b.completeness);
  EXPECT_LT(a.wrong_links, b.wrong_links);
  EXPECT_LE(a.wrong_links, 0.01);
}

TEST(Tracking, GapClosingAppearingVanishingAndSmoothedDerivatives) {
  // One tracer with constant acceleration, missing in frames 10 and 11; a second appears at
  // frame 5 and vanishes after frame 25.
  const Eigen::Vector3d v0(0.4, -0.1, 0.2), acc(30.0, 0, -10.0);
  TrackingOptions o = ChuteTracking();
  o.max_gap_frames = 2;
  Tracker tracker(o);
  const double dt = o.dt_s;
  for (int f = 0; f < 40; ++f) {
    std::vector<Particle3D> now;
    const double t = f * dt;
    if (f != 10 && f != 11) {
      Particle3D p;
      p.position = Eigen::Vector3d(0.0, 0.01, 0.0) + v0 * t + 0.5 * acc * t * t;
      now.push_back(p);
    }
    if (f >= 5 && f <= 25) {
      Particle3D q;
      q.position = Eigen::Vector3d(0.01, 0.0, 0.01 + 5e-4 * f);
      now.push_back(q);
    }
    tracker.AddFrame(f, now);
  }
  tracker.AddFrame(40, {});  // an empty frame is fine
  tracker.Finish();
  const auto tracks = tracker.TakeFinished();
  ASSERT_EQ(tracks.size(), 2u);
  const Track& a = tracks[0].points.front().frame == 0 ? tracks[0] : tracks[1];
  const Track& b = tracks[0].points.front().frame == 0 ? tracks[1] : tracks[0];
  EXPECT_EQ(a.points.size(), 38u);
  EXPECT_EQ(a.points.back().frame, 39);
  EXPECT_EQ(b.points.front().frame, 5);
  EXPECT_EQ(b.points.back().frame, 25);
  EXPECT_EQ(tracker.summary().gaps_closed, 1);
  for (const TrackPoint& p : a.points) {
    const double t = p.frame * dt;
    EXPECT_LE((p.velocity - (v0 + acc * t)).norm(), 1e-6);
    EXPECT_LE((p.acceleration - acc).norm(), 1e-3);
  }
  for (const TrackPoint& p : b.points) {
    EXPECT_LE((p.velocity - Eigen::Vector3d(0, 0, 5e-4 / dt)).norm(), 1e-9);
  }
}

TEST(Tracking, ShortTracksDroppedAndBadInput) {
  TrackingOptions o = ChuteTracking();
  o.min_length_frames = 5;
  Tracker tracker(o);
  for (int f = 0; f < 3; ++f) {
    Particle3D p;
    p.position = Eigen::Vector3d(0, 0, 1e-4 * f);
    tracker.AddFrame(f, std::vector<Particle3D>{p});
  }
  EXPECT_THROW(tracker.AddFrame(5, {}), InputError);  // frames 3 and 4 missing
  tracker.Finish();
  EXPECT_TRUE(tracker.TakeFinished().empty());
  EXPECT_EQ(tracker.summary().tracks_too_short, 1);
  TrackingOptions bad;
  bad.dt_s = 0;
  EXPECT_THROW(Tracker{bad}, InputError);
  std::string why;
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_NE(why.find("dt_s"), std::string::npos);
}

}  // namespace
}  // namespace chutelab::ptv
