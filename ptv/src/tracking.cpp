#include "chutelab/ptv/tracking.h"

#include <fmt/format.h>
#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <limits>

#include "chutelab/core/error.h"
#include "point_grid.h"

namespace chutelab::ptv {

bool TrackingOptions::IsValid(std::string* why) const {
  auto fail = [why](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (!(dt_s > 0)) return fail(fmt::format("dt_s = {}: must be > 0", dt_s));
  if (!(max_speed_m_s > 0)) {
    return fail(fmt::format("max_speed_m_s = {}: must be > 0", max_speed_m_s));
  }
  if (!(prediction_radius_m >= 0)) {
    return fail(fmt::format("prediction_radius_m = {}: must be >= 0", prediction_radius_m));
  }
  if (max_gap_frames < 0 || max_gap_frames > 10) {
    return fail(fmt::format("max_gap_frames = {}: must be in [0, 10]", max_gap_frames));
  }
  if (min_length_frames < 2) {
    return fail(fmt::format("min_length_frames = {}: must be >= 2", min_length_frames));
  }
  if (smoothing_half_window < 1) {
    return fail(fmt::format("smoothing_half_window = {}: must be >= 1", smoothing_half_window));
  }
  return true;
}

std::string TrackingSummary::BriefReport() const {
  return fmt::format(
      "{} frames, {} particles, {} linked into {} tracks ({} too short dropped, {} gaps closed)",
      frames, particles, linked_particles, tracks_kept, tracks_too_short, gaps_closed);
}

namespace {
TrackPoint MakePoint(std::int64_t frame, const Particle3D& p, int index) {
  TrackPoint t;
  t.frame = frame;
  t.position = p.position;
  t.residual_px = p.residual_px;
  t.cameras = p.cameras;
  t.point_index = index;
  return t;
}
}  // namespace

Tracker::Tracker(TrackingOptions options) : options_(options) {
  std::string why;
  if (!options_.IsValid(&why)) throw InputError("ptv.tracking." + why);
}

void Tracker::AddFrame(std::int64_t frame, std::span<const Particle3D> particles) {
  if (finished_all_) throw InputError("tracking: frame added after Finish()");
  ++summary_.frames;
  summary_.particles += static_cast<std::int64_t>(particles.size());
  Frame f{frame, std::vector<Particle3D>(particles.begin(), particles.end())};
  if (!started_) {
    started_ = true;
    for (std::size_t i = 0; i < f.particles.size(); ++i) {
      Active a;
      a.points.push_back(MakePoint(frame, f.particles[i], static_cast<int>(i)));
      active_.push_back(std::move(a));
    }
    last_frame_ = frame;
    return;
  }
  const std::int64_t expected = pending_.empty() ? last_frame_ + 1 : pending_.back().number + 1;
  if (frame != expected) {
    throw InputError(fmt::format("tracking: frame {} follows frame {}; frames must be consecutive",
                                 frame, expected - 1));
  }
  pending_.push_back(std::move(f));
  if (pending_.size() == 2) {
    Link(pending_[0], &pending_[1]);
    pending_.pop_front();
  }
}

void Tracker::Finish() {
  if (finished_all_) return;
  if (!pending_.empty()) {
    Link(pending_[0], nullptr);
    pending_.clear();
  }
  for (Active& a : active_) Close(std::move(a));
  active_.clear();
  finished_all_ = true;
}

std::vector<Track> Tracker::TakeFinished() {
  std::vector<Track> out;
  out.swap(finished_);
  return out;
}

void Tracker::Close(Active&& track) {
  if (static_cast<int>(track.points.size()) < options_.min_length_frames) {
    if (track.points.size() > 1) ++summary_.tracks_too_short;
    return;
  }
  Track t;
  t.id = next_id_++;
  t.points = std::move(track.points);
  SmoothTrack(&t, options_.dt_s, options_.smoothing_half_window);
  ++summary_.tracks_kept;
  summary_.linked_particles += static_cast<std::int64_t>(t.points.size());
  finished_.push_back(std::move(t));
}

namespace {

struct Edge {
  double cost;
  int track;
  int particle;
  bool operator<(const Edge& o) const {
    if (cost != o.cost) return cost < o.cost;
    if (track != o.track) return track < o.track;
    return particle < o.particle;
  }
};

}  // namespace

void Tracker::Link(const Frame& next, const Frame* after) {
  using Grid = internal::PointGrid<3>;
  const double r_start = options_.StartRadius();
  const double r_pred = options_.PredictionRadius();
  std::vector<Eigen::Vector3d> next_pos(next.particles.size());
  for (std::size_t i = 0; i < next_pos.size(); ++i) next_pos[i] = next.particles[i].position;
  std::vector<Eigen::Vector3d> after_pos;
  if (after) {
    after_pos.resize(after->particles.size());
    for (std::size_t i = 0; i < after_pos.size(); ++i) after_pos[i] = after->particles[i].position;
  }
  Grid next_grid, after_grid;
  next_grid.Build(next_pos, r_start);
  after_grid.Build(after_pos, r_pred);
  const bool lookahead = after && options_.criterion == LinkCriterion::kFourFrame;

  // Cost of continuing to `c` given the position extrapolated one frame past it: distance to the
  // nearest particle of frame n+2, or (unconfirmed) the prediction error plus r_pred, so
  // confirmed links always win.
  auto lookahead_cost = [&](const Eigen::Vector3d& extrapolated, double fallback) {
    if (lookahead) {
      double d = 0;
      if (after_grid.Nearest(extrapolated, r_pred, &d) >= 0) return d;
    }
    return fallback + r_pred;
  };

  std::vector<Edge> established, starts;
  for (std::size_t t = 0; t < active_.size(); ++t) {
    const Active& a = active_[t];
    const TrackPoint& last = a.points.back();
    const double steps = static_cast<double>(next.number - last.frame);
    if (a.points.size() == 1) {
      next_grid.ForEachWithin(last.position, r_start, [&](int c, double d2) {
        const Eigen::Vector3d& pc = next_pos[c];
        double cost = std::sqrt(d2);
        if (options_.criterion != LinkCriterion::kNearestNeighbour) {
          cost = lookahead_cost(2.0 * pc - last.position, cost);
        }
        starts.push_back({cost, static_cast<int>(t), c});
      });
      continue;
    }
    const TrackPoint& prev = a.points[a.points.size() - 2];
    const Eigen::Vector3d velocity =
        (last.position - prev.position) / static_cast<double>(last.frame - prev.frame);
    const Eigen::Vector3d predicted = last.position + velocity * steps;
    const double radius = r_pred * steps;
    next_grid.ForEachWithin(predicted, radius, [&](int c, double d2) {
      const Eigen::Vector3d& pc = next_pos[c];
      const double miss = std::sqrt(d2);
      double cost = miss;
      if (options_.criterion == LinkCriterion::kFourFrame) {
        // Ouellette et al. 2006: v~ and a~ from x_{n-1}, x_n and the candidate x_{n+1}, then
        // x~_{n+2} = x_{n+1} + v~ dt + a~ dt^2 / 2 (dt = one frame).
        const Eigen::Vector3d v_new = (pc - last.position) / steps;
        const Eigen::Vector3d accel = (v_new - velocity) / steps;
        cost = lookahead_cost(pc + v_new + 0.5 * accel, miss);
      }
      established.push_back({cost, static_cast<int>(t), c});
    });
  }

  std::vector<char> track_done(active_.size(), 0), particle_used(next_pos.size(), 0);
  auto assign = [&](std::vector<Edge>& edges) {
    std::sort(edges.begin(), edges.end());
    for (const Edge& e : edges) {
      if (track_done[e.track] || particle_used[e.particle]) continue;
      track_done[e.track] = 1;
      particle_used[e.particle] = 1;
      Active& a = active_[e.track];
      if (a.missed > 0) ++summary_.gaps_closed;
      a.missed = 0;
      const Particle3D& p = next.particles[e.particle];
      a.points.push_back(MakePoint(next.number, p, e.particle));
    }
  };
  // Established tracks first: their predictions are sharper than a start's guess.
  assign(established);
  assign(starts);

  std::vector<Active> still;
  still.reserve(active_.size() + next_pos.size());
  for (std::size_t t = 0; t < active_.size(); ++t) {
    Active& a = active_[t];
    if (!track_done[t]) {
      const bool can_wait = a.points.size() >= 2 && a.missed < options_.max_gap_frames;
      if (!can_wait) {
        Close(std::move(a));
        continue;
      }
      ++a.missed;
    }
    still.push_back(std::move(a));
  }
  for (std::size_t i = 0; i < next_pos.size(); ++i) {
    if (particle_used[i]) continue;
    Active a;
    const Particle3D& p = next.particles[i];
    a.points.push_back(MakePoint(next.number, p, static_cast<int>(i)));
    still.push_back(std::move(a));
  }
  active_.swap(still);
  last_frame_ = next.number;
}

void SmoothTrack(Track* track, double dt_s, int half_window) {
  auto& pts = track->points;
  const std::size_t n = pts.size();
  for (std::size_t i = 0; i < n; ++i) {
    const std::int64_t f0 = pts[i].frame;
    std::size_t lo = i, hi = i;
    while (lo > 0 && f0 - pts[lo - 1].frame <= half_window) --lo;
    while (hi + 1 < n && pts[hi + 1].frame - f0 <= half_window) ++hi;
    const std::size_t count = hi - lo + 1;
    pts[i].velocity.setZero();
    pts[i].acceleration.setZero();
    if (count < 2) continue;
    // Normal equations of p(t) = c0 + c1 t + c2 t^2 in frames, t relative to this point, so
    // they stay well conditioned (|t| <= half_window).
    double s[5] = {0, 0, 0, 0, 0};
    Eigen::Matrix<double, 3, 3> rhs = Eigen::Matrix3d::Zero();  // rows: sum t^k p
    for (std::size_t j = lo; j <= hi; ++j) {
      const double t = static_cast<double>(pts[j].frame - f0);
      double tk = 1;
      for (int k = 0; k < 5; ++k) {
        s[k] += tk;
        if (k < 3) rhs.row(k) += tk * pts[j].position.transpose();
        tk *= t;
      }
    }
    if (count >= 3) {
      Eigen::Matrix3d a;
      a << s[0], s[1], s[2], s[1], s[2], s[3], s[2], s[3], s[4];
      const Eigen::Matrix3d coef = a.ldlt().solve(rhs);
      pts[i].velocity = coef.row(1).transpose() / dt_s;
      pts[i].acceleration = 2.0 * coef.row(2).transpose() / (dt_s * dt_s);
    } else {
      Eigen::Matrix2d a;
      a << s[0], s[1], s[1], s[2];
      const Eigen::Matrix<double, 2, 3> coef = a.ldlt().solve(rhs.topRows<2>());
      pts[i].velocity = coef.row(1).transpose() / dt_s;
    }
  }
}

}  // namespace chutelab::ptv
