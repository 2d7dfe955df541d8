// Internal to the dem library: the engine's state (Engine::Impl) and the small helpers that its
// parts share. The engine is split by concern: engine.cpp (set-up, particles, energies),
// engine_neighbours.cpp (cells, Verlet and active lists, wall candidates), engine_contacts.cpp
// (pair and wall contact kernels), engine_forces.cpp (work parts, force evaluation and scatter),
// engine_integrate.cpp (kicks, drift, removal, Step), engine_checkpoint.cpp (Save, Load).
#pragma once

#include <immintrin.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <utility>
#include <vector>

#include "chutelab/dem/engine.h"
#include "chutelab/dem/ranks.h"

namespace chutelab::dem {
namespace internal {

// Per material pair: what the kernel needs. Damping is stored per sqrt(kg) so that polydisperse
// pairs get eta = c sqrt(m*) with their own effective mass.
struct Coef {
  double k_n = 0, k_t = 0, c_n = 0, c_t = 0, mu = 0;
  bool tangential = false;
  bool spring_cap = false;  // TangentialModel::kHistorySpringCap
};

// Integers travel between ranks (and in gathered records) inside doubles, bit for bit.
inline double BitsOf(std::int64_t v) {
  double d;
  std::memcpy(&d, &v, sizeof d);
  return d;
}
inline std::int64_t IntOf(double d) {
  std::int64_t v;
  std::memcpy(&v, &d, sizeof v);
  return v;
}

// "%.6g" of v, for messages.
std::string Fmt(double v);

// The nearest image of a z separation over a periodic length (|dz| < 1.5 len), branch-free.
[[gnu::always_inline]] inline double NearestImage(double dz, double len, double half) {
  return dz + ((dz > half ? -len : 0.0) + (dz < -half ? len : 0.0));
}

// Four pairs' squared distance (AVX2) from their coordinate differences, dz taken to its nearest
// image first when kPeriodic: the operations of NearestImage and of dx^2 + dy^2 + dz^2 per
// lane, so the bits are the scalar ones.
template <bool kPeriodic>
[[gnu::always_inline]] __attribute__((target("avx2"))) inline void SquaredDistance4(
    const __m256d& dx, const __m256d& dy, __m256d& dz, double len, double half, __m256d& r2) {
  if constexpr (kPeriodic) {
    const __m256d down =
        _mm256_and_pd(_mm256_cmp_pd(dz, _mm256_set1_pd(half), _CMP_GT_OQ), _mm256_set1_pd(-len));
    const __m256d up =
        _mm256_and_pd(_mm256_cmp_pd(dz, _mm256_set1_pd(-half), _CMP_LT_OQ), _mm256_set1_pd(len));
    dz = _mm256_add_pd(dz, _mm256_add_pd(down, up));
  }
  r2 = _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)),
                     _mm256_mul_pd(dz, dz));
}

// An active pair (see Engine::Impl::active_reach): its index in the Verlet list and its
// particles, so that the walk reads them in sequence rather than from the list's sparse entries.
struct ActivePair {
  int p, i, j;
};

struct HistoryEntry {
  std::int64_t a, b;  // ids, a < b
  double s[3];        // oriented as seen by particle a
};

// Contact of a sphere (centre p, reach = radius, or radius plus a margin for candidates) with a
// wall: the unit normal from the wall to the centre and the gap (centre to wall surface).
inline bool WallContact(const Wall& wall, double px, double py, double pz, double reach, double* n,
                        double* gap) {
  if (wall.kind == Wall::Kind::kPlane) {
    *gap = (px - wall.point.x()) * wall.normal.x() + (py - wall.point.y()) * wall.normal.y() +
           (pz - wall.point.z()) * wall.normal.z();
    n[0] = wall.normal.x();
    n[1] = wall.normal.y();
    n[2] = wall.normal.z();
    return *gap<reach&& * gap> - reach;
  }
  const double ax = px - wall.point.x(), ay = py - wall.point.y();
  if (wall.kind == Wall::Kind::kSemiCylinder && ay > 0) {
    // Above the axis only the rim edges at (+-R, 0) remain.
    const double ex = ax - (ax >= 0 ? wall.radius : -wall.radius);
    const double e = std::sqrt(ex * ex + ay * ay);
    if (!(e < reach && e > 0)) return false;
    *gap = e;
    n[0] = ex / e;
    n[1] = ay / e;
    n[2] = 0;
    return true;
  }
  const double rho = std::sqrt(ax * ax + ay * ay);
  *gap = wall.radius - rho;
  if (!(*gap<reach&& * gap> - reach && rho > 0)) return false;
  n[0] = -ax / rho;
  n[1] = -ay / rho;
  n[2] = 0;
  return true;
}

}  // namespace internal

struct Engine::Impl {
  EngineOptions opt;
  // The ranks the particles are spread over (engine_ranks.cpp). Each owns the particles of a
  // slab of whole cell layers along z, [0, own_end) of its arrays; after them the ghosts, copies
  // of the higher ranks' particles in the cell layer on either side of the slab. All are in the
  // order of one process (the stable cell order of the whole state), so every rank lists,
  // computes and sums its particles' pairs exactly as one process would.
  Ranks ranks;
  int own_end = 0;
  std::int64_t total = 0;        // particles over all ranks (after the last rebuild or removal)
  std::vector<int> layer_begin;  // rank q owns the cell layers [layer_begin[q], layer_begin[q + 1])
  // The ghosts' traffic between rebuilds: send_index[k] are the owned particles whose state goes
  // to send_rank[k] before each force evaluation; the ghosts from receive_rank[k] are the
  // particles [receive_at[k], receive_at[k] + receive_count[k]). Ghost own_end + g came from
  // receive_rank[ghost_block[g]], the ghost_slot[g]-th it sent.
  std::vector<int> send_rank, receive_rank, receive_at, receive_count, ghost_block, ghost_slot;
  std::vector<std::vector<int>> send_index;
  std::vector<std::vector<double>> send_buffer, receive_buffer, face_out, face_in;
  // True when the ghosts already hold the owners' state after the last drift (it came with the
  // step's maxima, TradeGhostsAndMaxima), so the force evaluation need not ask again.
  bool ghosts_current = false;
  // Seconds of work (not waiting for other ranks) and particle-steps since the last rebuild:
  // the cost per particle-step that moves the slab faces.
  double rank_busy = 0;
  double rank_particle_steps = 0;
  double face_wait = 0;  // seconds in SendFaceForces's exchange during this force evaluation
  std::vector<Wall> walls;
  std::vector<Sink> sinks;
  internal::Coef pp, pw;

  // Particle state, structure of arrays.
  std::vector<double> x, y, z, vx, vy, vz, wx, wy, wz;
  std::vector<double> fx, fy, fz, tx, ty, tz;
  std::vector<double> rad, mass, inv_mass, inv_inertia, density;
  std::vector<double> x0, y0, z0;  // positions at the last rebuild (they drift: drift_velocity)
  std::vector<std::int64_t> id;
  std::vector<std::uint8_t> tracer;
  // 1 once a particle has left (counted then); it stays until the next rebuild removes it, so
  // that the particles leaving the chute, one every few steps, do not each cost a rebuild.
  std::vector<std::uint8_t> gone;
  std::int64_t pending_gone = 0;
  std::vector<double> wall_shear;  // [particle][wall][3]
  std::vector<std::uint8_t> wall_touch;
  std::vector<double> diss;   // per particle, this step (track_energy)
  std::vector<double> ended;  // per particle: spring energy of its pair contacts that ended

  // Half Verlet list in CSR form, j > i, with its contact history.
  std::vector<int> nbr_start, nbr;
  std::vector<int> pair_i;  // first member of each pair
  std::vector<double> shear;
  std::vector<std::uint8_t> touching;
  std::vector<std::vector<int>> nbr_local;  // per thread: its share of the list at a rebuild

  // Wall candidates: particles that can touch a wall before they are listed again (ascending),
  // and their wall forces of this step (force, torque, dissipated energy).
  std::vector<int> wall_cand;
  std::vector<double> wall_buf;
  // One pair in contact this step: its particles and what they receive (force f on i, -f on j;
  // torque -r c on each, c = n x F_t; the dissipated energy when tracked), one cache line.
  struct alignas(64) ContactForce {
    int i, j;
    double f[3], c[3], diss;
  };
  // Work parts: part k owns the particles [part_begin[k], part_begin[k + 1]) (contiguous in
  // cell order, so slabs along z), the pairs of their rows and their wall candidates, in every
  // phase of a step. One thread works on one part, so a thread keeps to its own memory but at
  // the slab faces (on two cores a cache line that moves between them costs far more than the
  // arithmetic). The parts never change a result: see Scatter.
  struct alignas(64) Part {
    // The active pairs of its rows (see below), in pair order: the first active_count (the
    // vector only grows, so that a relist does not zero it first).
    std::vector<internal::ActivePair> active;
    int active_count = 0;
    // This step: the active pairs in contact, and those apart whose contact ended (index in
    // active, ascending).
    std::vector<int> hits, ended;
    std::vector<ContactForce> contacts;  // its pairs in contact this step, in pair order
    std::vector<int> cross;              // indices of those whose second particle a later part owns
    std::vector<int> dirty;              // its particles whose force or torque may be non-zero
    int cand_begin = 0, cand_end = 0;    // its wall candidates
    double busy = 0;  // seconds of work on it since the parts were made (not waiting)
  };
  std::vector<Part> parts;
  std::vector<int> part_begin;
  std::vector<ContactForce> face_forces;  // from lower ranks' pairs this step, in their order
  bool split_again = true;  // set by a rebuild: the sizes follow the parts' measured speed
  // After a rebuild (which permutes the arrays) every particle may hold a force (the dirty
  // lists are void) until the next force evaluation clears them all.
  bool zero_all = true;
  // Per particle: 1 if its force or torque may be non-zero. The kicks skip reading the force
  // arrays of the others (most particles touch nothing in a dilute flow).
  std::vector<std::uint8_t> has_force;
  // Displacements are measured from a common drift: the reference positions x0 move with
  // drift_velocity (the midrange of the velocities at the rebuild). A pair's gap changes by at
  // most |d_i - d_j|, d a displacement relative to any drift common to all particles, so the
  // lists only need the spread of the motion, not the motion: a granular bed moves as a body
  // (on the chute benchmark max |v - drift| is a quarter of max |v|).
  Eigen::Vector3d drift_velocity = Eigen::Vector3d::Zero();
  std::int64_t rebuild_step = 0;
  // A second, short list inside the Verlet list (kept per part): the pairs whose gap was below
  // 2 active_reach when it was made (and those in contact then). No particle has moved farther
  // from the drift than moved_since_active since then (the sum of dt max|v - drift| over the
  // steps), so no other pair can touch while that stays below active_reach.
  double active_reach = 0;
  double moved_since_active = 0;
  bool active_valid = false;
  // Absolute motion (the sum of dt max|v|) since the wall candidates were listed (walls do not
  // drift) and since the rebuild (it bounds how far z runs past a periodic box before the wrap).
  double moved_since_walls = 0;
  double moved_since_rebuild = 0;
  // A bound on the largest displacement from the drifting reference since the rebuild: the sum
  // of dt max|v - drift|, set to the exact value whenever it passes half the skin (the exact
  // value needs a pass over the reference positions, which most steps are spared).
  double deviation_bound = 0;
  std::vector<double> scratch;  // re-sorting buffer

  // Linked cells.
  int ncx = 1, ncy = 1, ncz = 1;
  double cell_x = 1, cell_y = 1, cell_z = 1;
  Eigen::Vector3d grid_lo = Eigen::Vector3d::Zero();
  std::vector<int> cell_start;
  std::vector<int> cell_of;

  double time = 0;
  std::int64_t step = 0;
  double dissipated = 0;
  double max_radius = 0;
  bool need_rebuild = true;
  bool forces_valid = false;
  EngineStats stats;
  std::vector<SinkCount> sink_counts;

  std::size_t n() const { return x.size(); }
  internal::Coef CoefFor(bool wall) const { return wall ? pw : pp; }

  bool distributed() const { return ranks.size() > 1; }
  void CheckTimeStep();
  void Rebuild(const std::vector<internal::HistoryEntry>* history = nullptr);
  std::vector<internal::HistoryEntry> CollectHistory() const;
  // The grid over the bounding box [p_lo, p_hi] of `particles` particles (over all ranks).
  void SetupCells(const Eigen::Vector3d& p_lo, const Eigen::Vector3d& p_hi, double particles);
  // Particle order[k] to place at + k of every per-particle array, resized to `size` particles.
  void Permute(const std::vector<int>& order, int at, int size);
  // One process's part of a rebuild: removes the particles that left, sorts by cell (stably, so
  // the order only depends on the state) and sets cell_of.
  void SortByCell();
  // This rank's part of a rebuild (engine_ranks.cpp): drops the ghosts and the particles that
  // left, moves each particle to the rank that owns its cell layer (the faces follow the
  // measured cost), sorts by cell, receives the new ghosts and keeps of `history` what its
  // pairs need. Sets cell_of and own_end.
  void Redistribute(std::vector<internal::HistoryEntry>& history);
  // Keeps only the owned particles (the lists are void until the rebuild).
  void DropGhosts();
  // The owned particles' positions, velocities and spins to the ranks that hold them as ghosts
  // (unless TradeGhostsAndMaxima brought them since the drift).
  void SendGhosts();
  // After a drift, one trade instead of two: the ghosts' state as SendGhosts sends it, and
  // `maxima` (the step's largest v^2 and u^2, its leavers and its non-finite flag) to every
  // rank; returns those reduced over the ranks (max, max, sum, max: exact in any order).
  std::array<double, 4> TradeGhostsAndMaxima(const std::array<double, 4>& maxima);
  void PackGhosts();
  void UnpackGhosts();
  // This rank's pair forces on ghosts to their owners, and theirs on this rank's particles into
  // face_forces (the pairs of an earlier particle, so they come first in one process's sums).
  void SendFaceForces();
  // One record per particle (every per-particle array) for the traffic between ranks.
  std::size_t RecordSize();
  void AppendRecord(int i, std::vector<double>& out);
  // Particles [at, at + count) from records `stride` values apart (the arrays are sized).
  void ReadRecords(const double* records, std::size_t count, std::size_t stride, std::size_t at);
  void FindWallCandidates();
  // Splits the particles into one part per thread (or one part), keeping the dirty lists.
  void Partition();
  // The per-part phases of a force evaluation, called by the thread that works on part k.
  void ListActive(int k);
  template <bool kPeriodic, bool kTrack>
  void PairForces(int k, std::int64_t& contacts, double& max_overlap);
  void WallForces(int k, std::int64_t& wall_contacts, double& max_overlap);
  void ClearForces(int k);
  void Scatter(int k);
  void ComputeForces();
  void Kick(double h);
  // `kicks` kicks of h each (0, 1 or 2: the end of one velocity-Verlet step and the start of the
  // next use the same forces), then the drift, in one pass; then the removal and rebuild checks.
  void KickDriftAndCheck(int kicks, double h);
  // The largest displacement of a particle from its drifting reference since the rebuild.
  double MaxDeviation() const;
  // Marks and counts the particles that left (through a sink, or out of the domain).
  void MarkLeaving();
  // Removes the marked particles from the arrays (the lists are void until the rebuild).
  void RemoveGone();
  void ThrowNonFinite();
  template <class F>
  void ForEachPerParticleArray(F&& f);
};

template <class F>
void Engine::Impl::ForEachPerParticleArray(F&& f) {
  for (auto* v :
       {&x,  &y,  &z,  &vx,  &vy,   &vz,       &wx,          &wy,      &wz, &fx, &fy, &fz,
        &tx, &ty, &tz, &rad, &mass, &inv_mass, &inv_inertia, &density, &x0, &y0, &z0, &diss}) {
    f(*v, 1);
  }
  f(id, 1);
  f(tracer, 1);
  f(gone, 1);
  f(wall_shear, 3 * walls.size());
  f(wall_touch, walls.size());
}

}  // namespace chutelab::dem
