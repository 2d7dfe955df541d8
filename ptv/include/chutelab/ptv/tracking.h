// Predictive 3-D tracking: nearest-neighbour starts confirmed by a three-frame extrapolation,
// then the four-frame best-estimate criterion of Ouellette, Xu & Bodenschatz (Exp. Fluids 40,
// 2006, sec. 2.3): a candidate in frame n+1 is scored by how close its own extrapolation lands to
// a particle in frame n+2. Links are resolved globally (lowest cost first, each particle and each
// track used once), gaps of a few missing frames are bridged, and velocity and acceleration come
// from a local quadratic fit along each finished track.
//
//   Tracker tracker(options);
//   for (frame ...) tracker.AddFrame(frame, particles);   // consecutive frame numbers
//   tracker.Finish();
//   std::vector<Track> tracks = tracker.TakeFinished();   // may also be called while streaming
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <deque>
#include <span>
#include <string>
#include <vector>

#include "chutelab/core/config.h"

namespace chutelab::ptv {

enum class LinkCriterion { kFourFrame, kThreeFrame, kNearestNeighbour };
inline constexpr EnumNames<LinkCriterion, 3> kLinkCriterionNames{
    {{"four_frame", LinkCriterion::kFourFrame},
     {"three_frame", LinkCriterion::kThreeFrame},
     {"nearest_neighbour", LinkCriterion::kNearestNeighbour}}};

struct TrackingOptions {
  double dt_s = 1.0 / 2000;    // time between frames
  double max_speed_m_s = 2.0;  // search radius for starts: max_speed_m_s * dt_s
  // Search radius around a predicted position (m); 0 = half the start radius.
  double prediction_radius_m = 0;
  LinkCriterion criterion = LinkCriterion::kFourFrame;
  int max_gap_frames = 2;         // missing frames bridged inside a track
  int min_length_frames = 5;      // shorter tracks are dropped (counted in the summary)
  int smoothing_half_window = 3;  // frames each side of the local quadratic fit

  bool IsValid(std::string* why) const;
  double StartRadius() const { return max_speed_m_s * dt_s; }
  double PredictionRadius() const {
    return prediction_radius_m > 0 ? prediction_radius_m : 0.5 * StartRadius();
  }
};

struct Particle3D {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  // m
  float residual_px = 0;                               // triangulation RMS reprojection error
  std::int32_t cameras = 0;                            // cameras that saw it (0: not known)
};

struct TrackPoint {
  std::int64_t frame = 0;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();      // m, as measured
  Eigen::Vector3d velocity = Eigen::Vector3d::Zero();      // m/s, from the smoothing fit
  Eigen::Vector3d acceleration = Eigen::Vector3d::Zero();  // m/s^2
  float residual_px = 0;
  std::int32_t cameras = 0;  // as Particle3D::cameras
  int point_index = -1;      // index of the particle in its frame's input list
};

struct Track {
  std::int64_t id = 0;             // sequential in the order tracks finish
  std::vector<TrackPoint> points;  // increasing frames; gaps leave frames out
};

struct TrackingSummary {
  std::int64_t frames = 0;
  std::int64_t particles = 0;         // input particles
  std::int64_t linked_particles = 0;  // in tracks kept
  std::int64_t tracks_kept = 0;
  std::int64_t tracks_too_short = 0;
  std::int64_t gaps_closed = 0;
  std::string BriefReport() const;
};

class Tracker {
 public:
  explicit Tracker(TrackingOptions options);  // InputError if options are invalid
  // Frames must be consecutive (an empty frame is an empty span). InputError otherwise.
  void AddFrame(std::int64_t frame, std::span<const Particle3D> particles);
  // Links the last frames and closes every track.
  void Finish();
  // Tracks finished so far (kept ones only), in order of id. Clears the internal list.
  std::vector<Track> TakeFinished();
  const TrackingSummary& summary() const { return summary_; }
  const TrackingOptions& options() const { return options_; }

 private:
  struct Frame {
    std::int64_t number = 0;
    std::vector<Particle3D> particles;
  };
  struct Active {
    std::vector<TrackPoint> points;
    int missed = 0;  // consecutive frames without a link
  };
  void Link(const Frame& next, const Frame* after);
  void Close(Active&& track);

  TrackingOptions options_;
  std::deque<Frame> pending_;  // frames not yet linked into (at most two)
  std::vector<Active> active_;
  std::vector<Track> finished_;
  std::int64_t next_id_ = 0;
  std::int64_t last_frame_ = 0;  // the frame the active tracks were last linked into
  bool started_ = false;
  bool finished_all_ = false;
  TrackingSummary summary_;
};

// Velocity and acceleration at every point from a least-squares quadratic in time over
// +-half_window frames (linear where fewer than three points are in reach).
void SmoothTrack(Track* track, double dt_s, int half_window);

}  // namespace chutelab::ptv
