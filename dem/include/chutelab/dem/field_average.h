// The averaged fields of a run (`fields/` of the run file, core/columns.h definitions) from
// samples of the particles: the same sums whether the samples come from the engine (RunScene)
// or from another code's dumps (`chutelab dem import`).
//
//   FieldAverager average(scene);             // the grid of dem.fields over the chute
//   for (...) average.Add(state);             // one sample: the particles at one time
//   RunFields fields = average.Fields(t0, t1);
//   WriteSnapshot(file, "000000", SnapshotOf(state, t));
#pragma once

#include <vector>

#include "chutelab/core/columns.h"
#include "chutelab/dem/engine.h"
#include "chutelab/dem/run_file.h"
#include "chutelab/dem/scene.h"

namespace chutelab::dem {

class FieldAverager {
 public:
  // Cells of dem.fields over the chute: x across [-R, R], y in [0, R], z from z_start to the
  // outlet; the surface layer is one particle diameter thick.
  explicit FieldAverager(const SceneOptions& scene);

  // Adds one sample (chute frame; uses x y z vx vy vz radius mass).
  void Add(const ParticleArrays& state);
  int samples() const { return samples_; }
  const ColumnGrid& grid() const { return grid_; }

  // The averages over the samples so far, with the averaging interval they cover (s).
  RunFields Fields(double average_from, double average_to) const;

 private:
  ColumnGrid grid_;
  double layer_ = 0;
  std::vector<double> volume_, mass_, mvx_, mvy_, mvz_;  // [z][y][x]
  std::vector<double> surf_vz_, surf_vx_;                // [z][x] sums over samples
  std::vector<double> surf_vz2_, surf_vx2_;              // [z][x] sums of squares
  std::vector<double> surf_count_;
  std::vector<double> bed_sum_, bed_sum2_, bed_count_;  // [z][x] of each sample's own bed height
  std::vector<double> sample_volume_;                   // [z][y][x] scratch: one sample's volume
  int samples_ = 0;
};

// One sample's particles as a run file snapshot (position, velocity, omega, radius, id).
Snapshot SnapshotOf(const ParticleArrays& state, double time_s);

}  // namespace chutelab::dem
