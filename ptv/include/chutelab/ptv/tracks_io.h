// PTV products on disk (docs/formats.md): tracks/{id, frame, X, Y, Z, U, V, W, AX, AY, AZ,
// residual_px, cameras} as parallel 1-D arrays sorted by id then frame, and the per-frame 3-D
// particles particles/{frame, X, Y, Z, residual_px, cameras}. Written through a spool file so a run
// of any length holds only one column in memory at the end.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "chutelab/core/hdf5.h"
#include "chutelab/ptv/tracking.h"

namespace chutelab::ptv {

struct FrameParticle {
  std::int64_t frame = 0;
  Eigen::Vector3d world = Eigen::Vector3d::Zero();
  float residual_px = 0;
  std::int32_t cameras = 0;
};

// Where RunPtv sends tracks and particles as they finish: the product (TrackWriter), or memory
// (the Python module).
class TrackSink {
 public:
  virtual ~TrackSink() = default;
  virtual void AddTrack(const Track& track) = 0;  // ids must increase
  virtual void AddParticles(const std::vector<FrameParticle>& particles) = 0;
};

// Accumulates tracks and particles in temporary files beside `h5_path`, then writes the HDF5
// product (and the optional CSV `id,frame,X,Y,Z`) in Finish().
class TrackWriter : public TrackSink {
 public:
  TrackWriter(std::string h5_path, std::string csv_path);
  ~TrackWriter() override;  // closes the spools (unnamed files: nothing is left on any exit)
  TrackWriter(const TrackWriter&) = delete;
  TrackWriter& operator=(const TrackWriter&) = delete;

  void AddTrack(const Track& track) override;  // ids must increase
  void AddParticles(const std::vector<FrameParticle>& particles) override;
  // Writes everything; `attributes` are set on the `tracks` group (dt_s, px-free numbers).
  // `dt_source`: where dt_s came from (tracks/dt_source; "" writes none).
  void Finish(const Provenance& provenance, double dt_s, const std::string& dt_source = "");

  std::int64_t track_count() const { return tracks_; }
  std::int64_t point_count() const { return points_; }

 private:
  std::string h5_path_, csv_path_, track_spool_, particle_spool_;
  std::FILE* track_file_ = nullptr;
  std::FILE* particle_file_ = nullptr;
  std::int64_t tracks_ = 0, points_ = 0, particles_ = 0;
};

// All tracks of a product, grouped by id (InputError naming the file if it is not one).
struct TrackSet {
  std::vector<std::int64_t> id, frame;
  std::vector<double> x, y, z;
  std::vector<std::int32_t> cameras;  // per point (empty in products written before it was)
  double dt_s = 0;
  // [begin, end) ranges of each track in the arrays.
  std::vector<std::pair<std::size_t, std::size_t>> ranges;
};
TrackSet ReadTracks(const std::string& h5_path);

}  // namespace chutelab::ptv
