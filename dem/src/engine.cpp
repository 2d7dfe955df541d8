#include "chutelab/dem/engine.h"

#include <omp.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <numeric>
#include <string>

#include "chutelab/core/error.h"
#include "chutelab/core/hdf5.h"

namespace chutelab::dem {

namespace {

// Per material pair: what the kernel needs. Damping is stored per sqrt(kg) so that polydisperse
// pairs get eta = c sqrt(m*) with their own effective mass.
struct Coef {
  double k_n = 0, k_t = 0, c_n = 0, c_t = 0, mu = 0;
  bool tangential = false;
};

Coef MakeCoef(const ContactOptions& options, double k_n, const std::string& where) {
  // Coefficients for m* = 1 kg: eta scales as sqrt(m*), k_t does not depend on m*.
  const ContactCoefficients c = CoefficientsFromRestitution(options, k_n, 1.0, where);
  return Coef{c.k_n, c.k_t, c.eta_n, c.eta_t, c.mu, c.tangential};
}

std::string Fmt(double v) {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%.6g", v);
  return buffer;
}

// Safety margin of the pair skip test (m): far above the rounding of the float gap (~1e-11 m)
// and of the positions.
constexpr double kGapMargin = 1e-9;

// The nearest image of a z separation over a periodic length (|dz| < 1.5 len), branch-free.
[[gnu::always_inline]] inline double NearestImage(double dz, double len, double half) {
  return dz + ((dz > half ? -len : 0.0) + (dz < -half ? len : 0.0));
}

struct HistoryEntry {
  std::int64_t a, b;  // ids, a < b
  double s[3];        // oriented as seen by particle a
};

bool KeyLess(const HistoryEntry& h, std::pair<std::int64_t, std::int64_t> key) {
  return h.a < key.first || (h.a == key.first && h.b < key.second);
}

}  // namespace

bool EngineOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (!(dt > 0) || !std::isfinite(dt)) return fail("dem.dt = " + Fmt(dt) + ": must be positive");
  if (!(skin > 0)) return fail("dem.skin = " + Fmt(skin) + ": must be positive");
  if (!(k_n_particle > 0) || !std::isfinite(k_n_particle)) {
    return fail("dem.contact.particle_particle.k_n = " + Fmt(k_n_particle) + ": must be positive");
  }
  if (!(k_n_wall > 0) || !std::isfinite(k_n_wall)) {
    return fail("dem.contact.particle_wall.k_n = " + Fmt(k_n_wall) + ": must be positive");
  }
  if (!particle_particle.IsValid(why, "dem.contact.particle_particle.")) return false;
  if (!particle_wall.IsValid(why, "dem.contact.particle_wall.")) return false;
  for (int k = 0; k < 3; ++k) {
    if (!(box_hi[k] > box_lo[k])) return fail("dem.box: upper corner must exceed lower corner");
  }
  if (!gravity.allFinite() || !frame_omega.allFinite() || !axis_point.allFinite()) {
    return fail("dem: gravity, rotation and axis must be finite");
  }
  if (!(min_steps_per_contact > 0)) {
    return fail("dem.min_steps_per_contact = " + Fmt(min_steps_per_contact) + ": must be positive");
  }
  return true;
}

Eigen::Vector3d FrameAcceleration(const Eigen::Vector3d& omega_frame,
                                  const Eigen::Vector3d& axis_point, const Eigen::Vector3d& r,
                                  const Eigen::Vector3d& v) {
  return -2 * omega_frame.cross(v) - omega_frame.cross(omega_frame.cross(r - axis_point));
}

struct Engine::Impl {
  EngineOptions opt;
  std::vector<Wall> walls;
  std::vector<Sink> sinks;
  Coef pp, pw;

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
    std::vector<int> active;             // active pairs of its rows (see below), in pair order
    std::vector<ContactForce> contacts;  // its pairs in contact this step, in pair order
    std::vector<int> cross;              // indices of those whose second particle a later part owns
    std::vector<int> dirty;              // its particles whose force or torque may be non-zero
    int cand_begin = 0, cand_end = 0;    // its wall candidates
    double busy = 0;  // seconds of work on it since the parts were made (not waiting)
  };
  std::vector<Part> parts;
  std::vector<int> part_begin;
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
  Coef CoefFor(bool wall) const { return wall ? pw : pp; }

  void CheckTimeStep();
  void Rebuild(const std::vector<HistoryEntry>* history = nullptr);
  std::vector<HistoryEntry> CollectHistory() const;
  void SetupCells();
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

void Engine::Impl::CheckTimeStep() {
  if (n() == 0) return;
  // The lightest particle sets the shortest contact.
  double m_min = std::numeric_limits<double>::infinity();
  for (double m : mass) m_min = std::min(m_min, m);
  const double m_pp = m_min / 2, m_pw = m_min;
  const double t_pp = ContactTime(pp.k_n, pp.c_n * std::sqrt(m_pp), m_pp);
  const double t_pw = ContactTime(pw.k_n, pw.c_n * std::sqrt(m_pw), m_pw);
  stats.contact_time_particle = t_pp;
  stats.contact_time_wall = t_pw;
  const double ratio = std::min(t_pp, t_pw) / opt.dt;
  if (ratio < opt.min_steps_per_contact) {
    const std::string message = "dem.dt = " + Fmt(opt.dt) + " s is too large: the contact time " +
                                Fmt(std::min(t_pp, t_pw)) + " s is only " + Fmt(ratio) +
                                " steps (need " + Fmt(opt.min_steps_per_contact) +
                                "); lower dt or k_n (see dem.stiffness.max_overlap)";
    if (opt.dt_check == DtCheck::kRefuse) throw InputError(message);
    if (std::find(stats.warnings.begin(), stats.warnings.end(), message) == stats.warnings.end()) {
      stats.warnings.push_back(message);
    }
  }
}

void Engine::Impl::SetupCells() {
  // The grid covers the particles' bounding box (the whole period along a periodic z), so a
  // large, mostly empty domain costs nothing; cells are at least one cutoff wide.
  const double cut = 2 * max_radius + opt.skin;
  grid_lo = opt.box_lo;
  Eigen::Vector3d hi = opt.box_hi;
  if (n() > 0) {
    Eigen::Vector3d p_lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
    Eigen::Vector3d p_hi = -p_lo;
    for (std::size_t i = 0; i < n(); ++i) {
      p_lo = p_lo.cwiseMin(Eigen::Vector3d(x[i], y[i], z[i]));
      p_hi = p_hi.cwiseMax(Eigen::Vector3d(x[i], y[i], z[i]));
    }
    for (int k = 0; k < (opt.periodic_z ? 2 : 3); ++k) {
      grid_lo[k] = std::max(opt.box_lo[k], p_lo[k] - 1e-9);
      hi[k] = std::min(opt.box_hi[k], p_hi[k] + 1e-9);
      if (hi[k] <= grid_lo[k]) hi[k] = grid_lo[k] + cut;
    }
  }
  const Eigen::Vector3d extent = hi - grid_lo;
  auto count = [&](double e) { return std::max(1, static_cast<int>(std::floor(e / cut))); };
  ncx = count(extent.x());
  ncy = count(extent.y());
  ncz = count(extent.z());
  // At most ~8 cells per particle; coarser cells stay correct, only slower.
  const double cap = 8.0 * static_cast<double>(n()) + 64;
  while (static_cast<double>(ncx) * ncy * ncz > cap) {
    if (ncx >= ncy && ncx >= ncz) {
      ncx = std::max(1, ncx / 2);
    } else if (ncy >= ncz) {
      ncy = std::max(1, ncy / 2);
    } else {
      ncz = std::max(1, ncz / 2);
    }
  }
  if (opt.periodic_z && ncz < 3) {
    throw InputError("dem.box: a periodic z length of " + Fmt(extent.z()) +
                     " m is shorter than three neighbour cells (" + Fmt(3 * cut) + " m)");
  }
  cell_x = extent.x() / ncx;
  cell_y = extent.y() / ncy;
  cell_z = extent.z() / ncz;
}

std::vector<HistoryEntry> Engine::Impl::CollectHistory() const {
  std::vector<HistoryEntry> history;
  // The list may predate particles just appended (AddParticles): only listed ones have history.
  const int count = nbr_start.empty() ? 0 : static_cast<int>(nbr_start.size()) - 1;
  for (int i = 0; i < count; ++i) {
    for (int p = nbr_start[i]; p < nbr_start[i + 1]; ++p) {
      if (!touching[p]) continue;
      const int j = nbr[p];
      const double* s = &shear[3 * p];
      if (s[0] == 0 && s[1] == 0 && s[2] == 0) continue;
      HistoryEntry h;
      const double sign = id[i] < id[j] ? 1.0 : -1.0;
      h.a = std::min(id[i], id[j]);
      h.b = std::max(id[i], id[j]);
      for (int k = 0; k < 3; ++k) h.s[k] = sign * s[k];
      history.push_back(h);
    }
  }
  std::sort(history.begin(), history.end(), [](const HistoryEntry& l, const HistoryEntry& r) {
    return l.a < r.a || (l.a == r.a && l.b < r.b);
  });
  return history;
}

void Engine::Impl::Rebuild(const std::vector<HistoryEntry>* given_history) {
  const double start = omp_get_wtime();
  const std::vector<HistoryEntry> history = given_history ? *given_history : CollectHistory();
  if (pending_gone > 0) RemoveGone();
  const int count = static_cast<int>(n());
  SetupCells();
  const double lo_z = opt.box_lo.z(), len_z = opt.box_hi.z() - opt.box_lo.z();
  if (opt.periodic_z) {
    for (int i = 0; i < count; ++i) {
      z[i] = lo_z + (z[i] - lo_z) - len_z * std::floor((z[i] - lo_z) / len_z);
      if (z[i] >= lo_z + len_z) z[i] -= len_z;
    }
  }
  // Counting sort by cell (stable, so the order only depends on the state).
  const int ncell = ncx * ncy * ncz;
  std::vector<int> cell(count);
#pragma omp parallel for schedule(static) if (count > opt.parallel_min_particles)
  for (int i = 0; i < count; ++i) {
    const int cx = std::clamp(static_cast<int>((x[i] - grid_lo.x()) / cell_x), 0, ncx - 1);
    const int cy = std::clamp(static_cast<int>((y[i] - grid_lo.y()) / cell_y), 0, ncy - 1);
    const int cz = std::clamp(static_cast<int>((z[i] - grid_lo.z()) / cell_z), 0, ncz - 1);
    cell[i] = (cz * ncy + cy) * ncx + cx;
  }
  cell_start.assign(ncell + 1, 0);
  for (int i = 0; i < count; ++i) ++cell_start[cell[i] + 1];
  for (int c = 0; c < ncell; ++c) cell_start[c + 1] += cell_start[c];
  std::vector<int> order(count);
  {
    std::vector<int> fill(cell_start.begin(), cell_start.end() - 1);
    for (int i = 0; i < count; ++i) order[fill[cell[i]]++] = i;
  }
  ForEachPerParticleArray([&](auto& v, std::size_t stride) {
    using T = typename std::decay_t<decltype(v)>::value_type;
    // The buffer is reused across rebuilds (no allocation once it has grown).
    const std::size_t bytes = v.size() * sizeof(T);
    if (scratch.size() * sizeof(double) < bytes) scratch.resize(bytes / sizeof(double) + 1);
    T* copy = reinterpret_cast<T*>(scratch.data());
    std::copy(v.begin(), v.end(), copy);
    if (stride == 1) {
#pragma omp parallel for schedule(static) if (count > opt.parallel_min_particles)
      for (int k = 0; k < count; ++k) v[k] = copy[order[k]];
    } else {
#pragma omp parallel for schedule(static) if (count > opt.parallel_min_particles)
      for (int k = 0; k < count; ++k) {
        std::copy_n(copy + order[k] * stride, stride, v.begin() + k * stride);
      }
    }
  });
  cell_of.resize(count);
  for (int k = 0; k < count; ++k) cell_of[k] = cell[order[k]];

  // Neighbour list (half list, j > i, within r_i + r_j + skin).
  nbr_start.assign(count + 1, 0);
  const double skin = opt.skin;
  const bool periodic = opt.periodic_z;
  // Particles are sorted by cell with x fastest, so the cells cx-1..cx+1 of one (y, z) row are
  // one index range: nine ranges per particle. Only j > i is listed (a half list); the
  // candidates are written unconditionally and kept by the test (no branch to mispredict).
  const double half_z = 0.5 * len_z;
  auto visit = [&](int i, std::vector<int>& out) {
    const int c = cell_of[i];
    const int cx = c % ncx, cy = (c / ncx) % ncy, cz = c / (ncx * ncy);
    const int x_lo = std::max(cx - 1, 0), x_hi = std::min(cx + 1, ncx - 1);
    const double xi = x[i], yi = y[i], zi = z[i], reach = rad[i] + skin;
    for (int dz = -1; dz <= 1; ++dz) {
      int zz = cz + dz;
      if (periodic) {
        zz = (zz + ncz) % ncz;
      } else if (zz < 0 || zz >= ncz) {
        continue;
      }
      for (int dy = -1; dy <= 1; ++dy) {
        const int yy = cy + dy;
        if (yy < 0 || yy >= ncy) continue;
        const int row = (zz * ncy + yy) * ncx;
        const int begin = std::max(cell_start[row + x_lo], i + 1);
        const int end = cell_start[row + x_hi + 1];
        if (begin >= end) continue;
        std::size_t at = out.size();
        out.resize(at + static_cast<std::size_t>(end - begin));
        int* o = out.data();
        for (int j = begin; j < end; ++j) {
          const double ddx = xi - x[j], ddy = yi - y[j];
          double ddz = zi - z[j];
          if (periodic) ddz = NearestImage(ddz, len_z, half_z);
          const double cut = reach + rad[j];
          o[at] = j;
          at += ddx * ddx + ddy * ddy + ddz * ddz < cut * cut;
        }
        out.resize(at);
      }
    }
  };
  // One pass: each thread lists its share of i (static schedule: contiguous and ascending with
  // the thread number) into its own buffer; the buffers are then concatenated in thread order.
  // Cells are visited in a fixed order: the list depends on the state only.
  const int nthreads = count > opt.parallel_min_particles ? omp_get_max_threads() : 1;
  nbr_local.resize(nthreads);
  for (auto& buffer : nbr_local) buffer.clear();
#pragma omp parallel num_threads(nthreads)
  {
    // A local vector while listing: the buffers' headers share cache lines, and a header that
    // two cores write in turn costs more than the search.
    std::vector<int> mine;
    mine.swap(nbr_local[omp_get_thread_num()]);
#pragma omp for schedule(static) nowait
    for (int i = 0; i < count; ++i) {
      const std::size_t before = mine.size();
      visit(i, mine);
      nbr_start[i + 1] = static_cast<int>(mine.size() - before);
    }
    mine.swap(nbr_local[omp_get_thread_num()]);
  }
  for (int i = 0; i < count; ++i) nbr_start[i + 1] += nbr_start[i];
  const int pairs = nbr_start[count];
  nbr.resize(pairs);
  {
    std::size_t at = 0;
    for (const auto& buffer : nbr_local) {
      std::copy(buffer.begin(), buffer.end(), nbr.begin() + at);
      at += buffer.size();
    }
    CHUTELAB_CHECK(at == static_cast<std::size_t>(pairs), "neighbour list shares");
  }
  pair_i.resize(pairs);
#pragma omp parallel for schedule(static) if (count > opt.parallel_min_particles)
  for (int i = 0; i < count; ++i) {
    for (int p = nbr_start[i]; p < nbr_start[i + 1]; ++p) pair_i[p] = i;
  }
  // assign() would reallocate to the exact size whenever the list grows a little (fresh pages:
  // page faults cost more than the list); reserve with headroom.
  auto fill = [](auto& v, std::size_t size, auto value) {
    if (v.capacity() < size) v.reserve(size + size / 4);
    v.assign(size, value);
  };
  fill(shear, 3 * static_cast<std::size_t>(pairs), 0.0);
  fill(touching, static_cast<std::size_t>(pairs), std::uint8_t{0});
  active_valid = false;
  // Carry the tangential springs over, keyed by particle ids.
  if (!history.empty()) {
    const bool track = opt.track_energy;
    // Without the energy tally every row is independent (own slots only).
#pragma omp parallel for schedule(static) if (count > opt.parallel_min_particles && !track)
    for (int i = 0; i < count; ++i) {
      for (int p = nbr_start[i]; p < nbr_start[i + 1]; ++p) {
        const int j = nbr[p];
        const double ddx = x[i] - x[j], ddy = y[i] - y[j];
        double ddz = z[i] - z[j];
        if (periodic) ddz -= len_z * std::nearbyint(ddz / len_z);
        const double rs = rad[i] + rad[j];
        // Apart now: the contact has ended (its spring energy is dissipated when tracked).
        const bool apart = ddx * ddx + ddy * ddy + ddz * ddz >= rs * rs;
        if (apart && !track) continue;
        const std::pair<std::int64_t, std::int64_t> key{std::min(id[i], id[j]),
                                                        std::max(id[i], id[j])};
        auto it = std::lower_bound(history.begin(), history.end(), key, KeyLess);
        if (it == history.end() || it->a != key.first || it->b != key.second) continue;
        if (apart) {
          dissipated +=
              0.5 * pp.k_t * (it->s[0] * it->s[0] + it->s[1] * it->s[1] + it->s[2] * it->s[2]);
          continue;
        }
        const double sign = id[i] < id[j] ? 1.0 : -1.0;
        for (int k = 0; k < 3; ++k) shear[3 * p + k] = sign * it->s[k];
        touching[p] = 1;
      }
    }
  }
  x0 = x;
  y0 = y;
  z0 = z;
  if (count > 0) {
    Eigen::Vector3d v_lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
    Eigen::Vector3d v_hi = -v_lo;
    for (int i = 0; i < count; ++i) {
      v_lo = v_lo.cwiseMin(Eigen::Vector3d(vx[i], vy[i], vz[i]));
      v_hi = v_hi.cwiseMax(Eigen::Vector3d(vx[i], vy[i], vz[i]));
    }
    drift_velocity = 0.5 * (v_lo + v_hi);
    if (!drift_velocity.allFinite()) drift_velocity.setZero();
  }
  rebuild_step = step;
  moved_since_rebuild = 0;
  deviation_bound = 0;
  FindWallCandidates();
  // Forces may have been restored (Load): every particle counts as having one until the next
  // force evaluation clears them all.
  zero_all = true;
  has_force.assign(count, 1);
  split_again = true;  // the parts are made again at the next step
  for (Part& part : parts) part.dirty.clear();
  stats.pairs = pairs;
  ++stats.rebuilds;
  stats.seconds.rebuild += omp_get_wtime() - start;
  need_rebuild = false;
}

namespace {

// Contact of a sphere (centre p, reach = radius, or radius plus a margin for candidates) with a
// wall: the unit normal from the wall to the centre and the gap (centre to wall surface).
bool WallContact(const Wall& wall, double px, double py, double pz, double reach, double* n,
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

// The tangential spring of one contact (particle-particle and particle-wall alike): turned with
// the contact plane keeping its length, advanced by the slip v_t dt, and, while sliding,
// shortened so that k_t |s| + eta_t v_t matches the Coulomb cap mu f_n. Returns the tangential
// force; `s` is updated in place and `old2` receives |s|^2 before the step (energy tally).
[[gnu::always_inline]] inline void TangentialSpring(const Coef& c, double eta_t, double fn,
                                                    const double n[3], const double vt[3],
                                                    double dt, double s[3], double f[3],
                                                    double* old2) {
  double sx = s[0], sy = s[1], sz = s[2];
  *old2 = sx * sx + sy * sy + sz * sz;
  if (*old2 > 0) {
    const double sn = sx * n[0] + sy * n[1] + sz * n[2];
    sx -= sn * n[0];
    sy -= sn * n[1];
    sz -= sn * n[2];
    const double new2 = sx * sx + sy * sy + sz * sz;
    if (new2 > 0) {
      const double scale = std::sqrt(*old2 / new2);
      sx *= scale;
      sy *= scale;
      sz *= scale;
    }
  }
  sx += vt[0] * dt;
  sy += vt[1] * dt;
  sz += vt[2] * dt;
  double ftx = -c.k_t * sx - eta_t * vt[0];
  double fty = -c.k_t * sy - eta_t * vt[1];
  double ftz = -c.k_t * sz - eta_t * vt[2];
  const double ft2 = ftx * ftx + fty * fty + ftz * ftz;
  const double cap = c.mu * fn;
  if (ft2 > cap * cap) {
    // Sliding: cap the force and shorten the spring to match it.
    const double scale = cap / std::sqrt(ft2);
    ftx *= scale;
    fty *= scale;
    ftz *= scale;
    const double inv_k = 1.0 / c.k_t;
    sx = -(ftx + eta_t * vt[0]) * inv_k;
    sy = -(fty + eta_t * vt[1]) * inv_k;
    sz = -(ftz + eta_t * vt[2]) * inv_k;
  }
  s[0] = sx;
  s[1] = sy;
  s[2] = sz;
  f[0] = ftx;
  f[1] = fty;
  f[2] = ftz;
}

// The energy one contact's tangential force dissipates over the step (energy tally): its work on
// the slip at the mid-step velocities (vt advanced by e, the relative velocity change over half
// a step, and ew, that of r w), less the change of the spring energy (s now, old2 = |s|^2 before).
[[gnu::always_inline]] inline double TangentialDissipation(double k_t, const double n[3],
                                                           const double vt[3], const double e[3],
                                                           const double ew[3], const double ft[3],
                                                           const double s[3], double old2,
                                                           double dt) {
  const double nx = n[0], ny = n[1], nz = n[2];
  const double dn = e[0] * nx + e[1] * ny + e[2] * nz;
  const double ux = vt[0] + e[0] - dn * nx - (ew[1] * nz - ew[2] * ny);
  const double uy = vt[1] + e[1] - dn * ny - (ew[2] * nx - ew[0] * nz);
  const double uz = vt[2] + e[2] - dn * nz - (ew[0] * ny - ew[1] * nx);
  return -(ft[0] * ux + ft[1] * uy + ft[2] * uz) * dt -
         0.5 * k_t * (s[0] * s[0] + s[1] * s[1] + s[2] * s[2] - old2);
}

}  // namespace

void Engine::Impl::FindWallCandidates() {
  // A particle moves less than half the skin between rebuilds and every wall's gap is a distance
  // (1-Lipschitz in the position), so one farther than radius + skin cannot touch before the
  // next rebuild. Particles in contact now stay candidates whatever the geometry says.
  wall_cand.clear();
  const std::size_t nw = walls.size();
  const int count = static_cast<int>(n());
  std::vector<std::uint8_t> near(count, 0);
#pragma omp parallel for schedule(static) if (count > opt.parallel_min_particles)
  for (int i = 0; i < count; ++i) {
    for (std::size_t w = 0; w < nw && !near[i]; ++w) {
      double normal[3], gap;
      near[i] = wall_touch[i * nw + w] ||
                WallContact(walls[w], x[i], y[i], z[i], rad[i] + opt.skin, normal, &gap);
    }
  }
  for (int i = 0; i < count; ++i) {
    if (near[i]) wall_cand.push_back(i);
  }
  wall_buf.resize(7 * wall_cand.size());
  moved_since_walls = 0;
}

void Engine::Impl::Partition() {
  const int count = static_cast<int>(n());
  const int np =
      !opt.track_energy && count > opt.parallel_min_particles ? omp_get_max_threads() : 1;
  if (!split_again && static_cast<int>(part_begin.size()) == np + 1 && part_begin[np] == count) {
    return;
  }
  split_again = false;
  // Part sizes follow the speed each part was worked at since the last split (a slab with more
  // contacts, or a core that a neighbour slows, gets fewer particles), halfway from the old
  // sizes, and never below a quarter of an even share. The split changes no result.
  std::vector<double> share(np, 1.0 / np);
  if (static_cast<int>(parts.size()) == np && static_cast<int>(part_begin.size()) == np + 1) {
    double total_rate = 0;
    std::vector<double> rate(np, 0.0);
    bool timed = true;
    for (int k = 0; k < np; ++k) {
      const double size = part_begin[k + 1] - part_begin[k];
      timed = timed && parts[k].busy > 0 && size > 0;
      rate[k] = timed ? size / parts[k].busy : 0;
      total_rate += rate[k];
    }
    if (timed && part_begin[np] > 0) {
      double sum = 0;
      for (int k = 0; k < np; ++k) {
        const double old = static_cast<double>(part_begin[k + 1] - part_begin[k]) / part_begin[np];
        share[k] = std::max(0.25 / np, 0.5 * (old + rate[k] / total_rate));
        sum += share[k];
      }
      for (double& f : share) f /= sum;
    }
  }
  // The dirty lists go to the new owners (order within a list does not matter); after a
  // rebuild they are empty (zero_all).
  std::vector<int> dirty;
  for (Part& part : parts) dirty.insert(dirty.end(), part.dirty.begin(), part.dirty.end());
  parts.resize(np);
  for (Part& part : parts) {
    part.active.clear();
    part.dirty.clear();
    part.busy = 0;
  }
  part_begin.resize(np + 1);
  double at = 0;
  part_begin[0] = 0;
  for (int k = 1; k < np; ++k) {
    at += share[k - 1];
    part_begin[k] = std::clamp(static_cast<int>(std::lround(at * count)), part_begin[k - 1], count);
  }
  part_begin[np] = count;
  for (const int i : dirty) {
    const int k = static_cast<int>(std::upper_bound(part_begin.begin(), part_begin.end(), i) -
                                   part_begin.begin()) -
                  1;
    parts[k].dirty.push_back(i);
  }
  active_valid = false;
}

void Engine::Impl::ListActive(int k) {
  const bool periodic = opt.periodic_z;
  const double len_z = opt.box_hi.z() - opt.box_lo.z(), half_z = 0.5 * len_z;
  const double reach = 2 * active_reach + kGapMargin;
  const double* X = x.data();
  const double* Y = y.data();
  const double* Z = z.data();
  const double* R = rad.data();
  const int* NS = nbr_start.data();
  const int* NB = nbr.data();
  const std::uint8_t* TOUCH = touching.data();
  std::vector<int>& mine = parts[k].active;
  mine.clear();
  for (int i = part_begin[k]; i < part_begin[k + 1]; ++i) {
    const int begin = NS[i], end = NS[i + 1];
    if (begin == end) continue;
    const double xi = X[i], yi = Y[i], zi = Z[i], ri = R[i] + reach;
    std::size_t at = mine.size();
    mine.resize(at + static_cast<std::size_t>(end - begin));
    int* out = mine.data();
    for (int p = begin; p < end; ++p) {
      const int j = NB[p];
      const double dx = xi - X[j], dy = yi - Y[j];
      double dz = zi - Z[j];
      if (periodic) dz = NearestImage(dz, len_z, half_z);
      const double cut = ri + R[j];
      out[at] = p;
      // A pair in contact stays listed, so that its history is cleared when it separates.
      at += (dx * dx + dy * dy + dz * dz < cut * cut) | (TOUCH[p] != 0);
    }
    mine.resize(at);
  }
}

template <bool kPeriodic, bool kTrack>
void Engine::Impl::PairForces(int k, std::int64_t& contacts_out, double& max_overlap_out) {
  const double dt = opt.dt;
  const double len_z = opt.box_hi.z() - opt.box_lo.z(), half_z = 0.5 * len_z;
  const double ox = opt.frame_omega.x(), oy = opt.frame_omega.y(), oz = opt.frame_omega.z();
  const Coef c_pp = pp;
  const double* __restrict X = x.data();
  const double* __restrict Y = y.data();
  const double* __restrict Z = z.data();
  const double* __restrict VX = vx.data();
  const double* __restrict VY = vy.data();
  const double* __restrict VZ = vz.data();
  const double* __restrict WX = wx.data();
  const double* __restrict WY = wy.data();
  const double* __restrict WZ = wz.data();
  const double* __restrict R = rad.data();
  const double* __restrict M = mass.data();
  const int* __restrict NB = nbr.data();
  double* __restrict S = shear.data();
  std::uint8_t* __restrict TOUCH = touching.data();
  double* ENDED = kTrack ? ended.data() : nullptr;
  const double* FXP = fx.data();  // still the previous step's forces here
  const double* FYP = fy.data();
  const double* FZP = fz.data();
  const double* TXP = tx.data();
  const double* TYP = ty.data();
  const double* TZP = tz.data();
  const double* IMP = inv_mass.data();
  const double* IIP = inv_inertia.data();
  std::int64_t contacts = 0;
  double max_overlap = 0;

  // The part lists its pairs in contact, with their forces, in pair order, and apart those
  // whose second particle a later part owns (j > i, so never an earlier one).
  Part& part = parts[k];
  part.contacts.clear();
  part.cross.clear();
  const int own_end = part_begin[k + 1];
  const int nactive = static_cast<int>(part.active.size());
  const int* __restrict ACT = part.active.data();
  const int* __restrict PI = pair_i.data();
  {
    {
      for (int a = 0; a < nactive; ++a) {
        const int p = ACT[a];
        const int i = PI[p], j = NB[p];
        const double xi = X[i], yi = Y[i], zi = Z[i], ri = R[i];
        const double dx = xi - X[j], dy = yi - Y[j];
        double dz = zi - Z[j];
        if constexpr (kPeriodic) {
          dz = NearestImage(dz, len_z, half_z);
        }
        const double r2 = dx * dx + dy * dy + dz * dz;
        const double rs = ri + R[j];
        // Most listed pairs are not in contact: this test is all they cost.
        if (r2 >= rs * rs) {
          if (TOUCH[p]) {
            TOUCH[p] = 0;
            if constexpr (kTrack) {
              ENDED[i] +=
                  0.5 * c_pp.k_t *
                  (S[3 * p] * S[3 * p] + S[3 * p + 1] * S[3 * p + 1] + S[3 * p + 2] * S[3 * p + 2]);
            }
            S[3 * p] = S[3 * p + 1] = S[3 * p + 2] = 0;
          }
          continue;
        }
        // n points from j to i; the force stored is the force on i.
        const double r = std::sqrt(r2);
        const double inv_r = 1.0 / r;
        const double n3[3] = {dx * inv_r, dy * inv_r, dz * inv_r};
        const double nx = n3[0], ny = n3[1], nz = n3[2];
        const double delta = rs - r;
        const double rvx = VX[i] - VX[j], rvy = VY[i] - VY[j], rvz = VZ[i] - VZ[j];
        const double vn = rvx * nx + rvy * ny + rvz * nz;
        const double mi = M[i], mj = M[j];
        const double sqrt_m = std::sqrt(mi * mj / (mi + mj));
        const double fn_spring = c_pp.k_n * delta;
        double fn = fn_spring - c_pp.c_n * sqrt_m * vn;
        if (fn < 0) fn = 0;  // never attractive
        double fxp = fn * nx, fyp = fn * ny, fzp = fn * nz;
        double cx = 0, cy = 0, cz = 0;
        // The tally of dissipated energy uses the velocities half a step on (from the previous
        // step's forces): the force acts over the step around that time, so the balance closes to
        // second order in dt.
        double ex = 0, ey = 0, ez = 0, ewx = 0, ewy = 0, ewz = 0;
        if constexpr (kTrack) {
          const double h = 0.5 * dt;
          ex = h * (FXP[i] * IMP[i] - FXP[j] * IMP[j]);
          ey = h * (FYP[i] * IMP[i] - FYP[j] * IMP[j]);
          ez = h * (FZP[i] * IMP[i] - FZP[j] * IMP[j]);
          ewx = h * (ri * TXP[i] * IIP[i] + R[j] * TXP[j] * IIP[j]);
          ewy = h * (ri * TYP[i] * IIP[i] + R[j] * TYP[j] * IIP[j]);
          ewz = h * (ri * TZP[i] * IIP[i] + R[j] * TZP[j] * IIP[j]);
        }
        double diss_p = 0;
        if constexpr (kTrack) {
          const double vn_e = vn + ex * nx + ey * ny + ez * nz;
          diss_p = -(fn - fn_spring) * vn_e * dt;
        }
        if (c_pp.tangential) {
          const double rj = R[j];
          const double swx = ri * (WX[i] - ox) + rj * (WX[j] - ox);
          const double swy = ri * (WY[i] - oy) + rj * (WY[j] - oy);
          const double swz = ri * (WZ[i] - oz) + rj * (WZ[j] - oz);
          // slip of the contact points: v_rel - v_n n - (r_i w_i + r_j w_j) x n
          const double vt[3] = {rvx - vn * nx - (swy * nz - swz * ny),
                                rvy - vn * ny - (swz * nx - swx * nz),
                                rvz - vn * nz - (swx * ny - swy * nx)};
          double ft[3], old2;
          double* s = &S[3 * p];
          TangentialSpring(c_pp, c_pp.c_t * sqrt_m, fn, n3, vt, dt, s, ft, &old2);
          if constexpr (kTrack) {
            const double e[3] = {ex, ey, ez}, ew[3] = {ewx, ewy, ewz};
            diss_p += TangentialDissipation(c_pp.k_t, n3, vt, e, ew, ft, s, old2, dt);
          }
          fxp += ft[0];
          fyp += ft[1];
          fzp += ft[2];
          cx = ny * ft[2] - nz * ft[1];
          cy = nz * ft[0] - nx * ft[2];
          cz = nx * ft[1] - ny * ft[0];
        }
        TOUCH[p] = 1;
        if (j >= own_end) part.cross.push_back(static_cast<int>(part.contacts.size()));
        part.contacts.push_back({i, j, {fxp, fyp, fzp}, {cx, cy, cz}, diss_p});
        ++contacts;
        if (delta > max_overlap) max_overlap = delta;
      }
    }
  }
  contacts_out += contacts;
  max_overlap_out = std::max(max_overlap_out, max_overlap);
}

void Engine::Impl::WallForces(int k, std::int64_t& wall_contacts_out, double& max_overlap_out) {
  // Only the part's candidates; the results go to wall_buf (force, torque, dissipated energy
  // per candidate) because the energy tally still reads the previous forces.
  const int nwall = static_cast<int>(walls.size());
  const double dt = opt.dt;
  const double ox = opt.frame_omega.x(), oy = opt.frame_omega.y(), oz = opt.frame_omega.z();
  const bool track = opt.track_energy;
  const Coef c_pw = pw;
  std::int64_t wall_contacts = 0;
  double max_overlap = 0;
  for (int c = parts[k].cand_begin; c < parts[k].cand_end; ++c) {
    const int i = wall_cand[c];
    double f0 = 0, f1 = 0, f2 = 0, t0 = 0, t1 = 0, t2 = 0, d = 0;
    const double ri = rad[i];
    for (int w = 0; w < nwall; ++w) {
      double n3[3], gap = 0;  // n from the wall to the centre
      const bool hit = WallContact(walls[w], x[i], y[i], z[i], ri, n3, &gap);
      const double nx = n3[0], ny = n3[1], nz = n3[2];
      double* s = &wall_shear[(static_cast<std::size_t>(i) * nwall + w) * 3];
      std::uint8_t& touch = wall_touch[static_cast<std::size_t>(i) * nwall + w];
      if (!hit) {
        if (touch) {
          touch = 0;
          if (track) d += 0.5 * c_pw.k_t * (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]);
          s[0] = s[1] = s[2] = 0;
        }
        continue;
      }
      touch = 1;
      ++wall_contacts;
      const double delta = ri - gap;
      if (delta > max_overlap) max_overlap = delta;
      const double vxi = vx[i], vyi = vy[i], vzi = vz[i];
      const double vn = vxi * nx + vyi * ny + vzi * nz;
      const double sqrt_m = std::sqrt(mass[i]);
      const double fn_spring = c_pw.k_n * delta;
      double fn = fn_spring - c_pw.c_n * sqrt_m * vn;
      if (fn < 0) fn = 0;
      f0 += fn * nx;
      f1 += fn * ny;
      f2 += fn * nz;
      double ex = 0, ey = 0, ez = 0, ewx = 0, ewy = 0, ewz = 0;
      if (track) {
        const double h = 0.5 * dt;
        ex = h * (fx[i] * inv_mass[i] + opt.gravity.x());
        ey = h * (fy[i] * inv_mass[i] + opt.gravity.y());
        ez = h * (fz[i] * inv_mass[i] + opt.gravity.z());
        ewx = h * ri * tx[i] * inv_inertia[i];
        ewy = h * ri * ty[i] * inv_inertia[i];
        ewz = h * ri * tz[i] * inv_inertia[i];
        d += -(fn - fn_spring) * (vn + ex * nx + ey * ny + ez * nz) * dt;
      }
      if (!c_pw.tangential) continue;
      const double swx = ri * (wx[i] - ox), swy = ri * (wy[i] - oy), swz = ri * (wz[i] - oz);
      const double vt[3] = {vxi - vn * nx - (swy * nz - swz * ny),
                            vyi - vn * ny - (swz * nx - swx * nz),
                            vzi - vn * nz - (swx * ny - swy * nx)};
      double ft[3], old2;
      TangentialSpring(c_pw, c_pw.c_t * sqrt_m, fn, n3, vt, dt, s, ft, &old2);
      if (track) {
        const double e[3] = {ex, ey, ez}, ew[3] = {ewx, ewy, ewz};
        d += TangentialDissipation(c_pw.k_t, n3, vt, e, ew, ft, s, old2, dt);
      }
      f0 += ft[0];
      f1 += ft[1];
      f2 += ft[2];
      // torque = (-r n) x F_t
      t0 += -ri * (ny * ft[2] - nz * ft[1]);
      t1 += -ri * (nz * ft[0] - nx * ft[2]);
      t2 += -ri * (nx * ft[1] - ny * ft[0]);
    }
    double* b = &wall_buf[7 * static_cast<std::size_t>(c)];
    b[0] = f0;
    b[1] = f1;
    b[2] = f2;
    b[3] = t0;
    b[4] = t1;
    b[5] = t2;
    b[6] = d;
  }
  wall_contacts_out += wall_contacts;
  max_overlap_out = std::max(max_overlap_out, max_overlap);
}

void Engine::Impl::ClearForces(int k) {
  // Only the particles that had a force (a rebuild clears all); no other part reads them now.
  Part& part = parts[k];
  double* FX = fx.data();
  double* FY = fy.data();
  double* FZ = fz.data();
  double* TX = tx.data();
  double* TY = ty.data();
  double* TZ = tz.data();
  std::uint8_t* HF = has_force.data();
  if (zero_all) {
    const int begin = part_begin[k], end = part_begin[k + 1];
    for (double* v : {FX, FY, FZ, TX, TY, TZ}) std::fill(v + begin, v + end, 0.0);
    std::fill(HF + begin, HF + end, 0);
  } else {
    for (const int i : part.dirty) {
      FX[i] = FY[i] = FZ[i] = TX[i] = TY[i] = TZ[i] = 0;
      HF[i] = 0;
    }
  }
  part.dirty.clear();
}

void Engine::Impl::Scatter(int k) {
  // Part k sums the forces on its own particles, in the order a single thread would: the wall,
  // then every pair in pair order. A particle's pairs with an earlier part's particle come
  // first (their rows come first, and j > i), from those parts' cross lists; then its own
  // part's contacts. So the bits do not depend on the number of parts.
  Part& part = parts[k];
  const int own_begin = part_begin[k], own_end = part_begin[k + 1];
  const bool track = opt.track_energy;
  double* FX = fx.data();
  double* FY = fy.data();
  double* FZ = fz.data();
  double* TX = tx.data();
  double* TY = ty.data();
  double* TZ = tz.data();
  double* DI = diss.data();
  std::uint8_t* HF = has_force.data();
  auto mark = [&](int i) {
    if (!HF[i]) part.dirty.push_back(i);
    HF[i] = 1;
  };
  for (int c = part.cand_begin; c < part.cand_end; ++c) {
    const int i = wall_cand[c];
    const double* b = &wall_buf[7 * static_cast<std::size_t>(c)];
    if (track) DI[i] += b[6];
    if (b[0] == 0 && b[1] == 0 && b[2] == 0 && b[3] == 0 && b[4] == 0 && b[5] == 0) continue;
    FX[i] = b[0];
    FY[i] = b[1];
    FZ[i] = b[2];
    TX[i] = b[3];
    TY[i] = b[4];
    TZ[i] = b[5];
    mark(i);
  }
  const double* R = rad.data();
  auto add_to_j = [&](const ContactForce& cf) {
    const int j = cf.j;
    FX[j] -= cf.f[0];
    FY[j] -= cf.f[1];
    FZ[j] -= cf.f[2];
    TX[j] -= R[j] * cf.c[0];
    TY[j] -= R[j] * cf.c[1];
    TZ[j] -= R[j] * cf.c[2];
    mark(j);
  };
  for (int q = 0; q < k; ++q) {
    for (const int index : parts[q].cross) {
      const ContactForce& cf = parts[q].contacts[index];
      if (cf.j >= own_begin && cf.j < own_end) add_to_j(cf);
    }
  }
  for (const ContactForce& cf : part.contacts) {
    const int i = cf.i;
    FX[i] += cf.f[0];
    FY[i] += cf.f[1];
    FZ[i] += cf.f[2];
    TX[i] -= R[i] * cf.c[0];
    TY[i] -= R[i] * cf.c[1];
    TZ[i] -= R[i] * cf.c[2];
    if (track) DI[i] += cf.diss;
    mark(i);
    if (cf.j < own_end) add_to_j(cf);
  }
}

void Engine::Impl::ComputeForces() {
  const int count = static_cast<int>(n());
  const bool track = opt.track_energy;
  Partition();
  const int np = static_cast<int>(parts.size());
  auto& seconds = stats.seconds;
  double start = omp_get_wtime();
  // The active lists are made again when a particle may have left the reach (all parts at
  // once); the wall candidates when a particle may have moved half the skin.
  const bool relist = !active_valid || moved_since_active > active_reach;
  if (relist) {
    // The reach trades the cost of the pass over the whole Verlet list against the length of
    // the list that every step walks: a 32nd of the skin was the fastest on the chute
    // benchmark (bench/RESULTS.md).
    active_reach = opt.skin / 32;
    moved_since_active = 0;
    active_valid = true;
    ++stats.active_lists;
  }
  if (moved_since_walls > 0.5 * opt.skin) FindWallCandidates();
  for (int k = 0; k < np; ++k) {
    auto cand = [&](int i) {
      return static_cast<int>(std::lower_bound(wall_cand.begin(), wall_cand.end(), i) -
                              wall_cand.begin());
    };
    parts[k].cand_begin = cand(part_begin[k]);
    parts[k].cand_end = cand(part_begin[k + 1]);
  }
  if (track) ended.assign(count, 0.0);
  std::int64_t contacts = 0, wall_contacts = 0;
  double max_overlap = 0;
  double t_pairs = 0, t_walls = 0;
  const bool periodic = opt.periodic_z;
#pragma omp parallel num_threads(np) reduction(+ : contacts, wall_contacts) \
    reduction(max : max_overlap)
  {
    const int t = omp_get_thread_num(), nt = omp_get_num_threads();
    for (int k = t; k < np; k += nt) {
      const double part_start = omp_get_wtime();
      if (relist) ListActive(k);
      if (periodic) {
        track ? PairForces<true, true>(k, contacts, max_overlap)
              : PairForces<true, false>(k, contacts, max_overlap);
      } else {
        track ? PairForces<false, true>(k, contacts, max_overlap)
              : PairForces<false, false>(k, contacts, max_overlap);
      }
      if (t == 0) t_pairs = omp_get_wtime();
      WallForces(k, wall_contacts, max_overlap);
      ClearForces(k);
      const double part_end = omp_get_wtime();
      parts[k].busy += part_end - part_start;
      if (t == 0) t_walls = part_end;
    }
#pragma omp barrier
    // The tally starts from the contacts that ended (one part when tracking).
    if (track) std::copy(ended.begin(), ended.end(), diss.begin());
    for (int k = t; k < np; k += nt) {
      const double part_start = omp_get_wtime();
      Scatter(k);
      parts[k].busy += omp_get_wtime() - part_start;
    }
  }
  zero_all = false;
  if (track) {
    double sum = 0;
    for (int i = 0; i < count; ++i) sum += diss[i];
    dissipated += sum;
  }
  const double now = omp_get_wtime();
  seconds.pairs += t_pairs - start;
  seconds.walls += t_walls - t_pairs;
  seconds.scatter += now - t_walls;
  std::int64_t active_pairs = 0;
  for (const Part& part : parts) active_pairs += static_cast<std::int64_t>(part.active.size());
  stats.active_pairs = active_pairs;
  stats.contacts = contacts;
  stats.wall_contacts = wall_contacts;
  stats.max_overlap = max_overlap;
  forces_valid = true;
}

namespace {

// One kick of h in the rotating frame, on scalars (the kernels inline it): with b = h Omega and
// b_s = h Omega / 2, the implicit midpoint rule gives v' + b x v' = v - b x v + h a (Coriolis)
// and w' + b_s x w' = w - b_s x w + h T / I (Coriolis torque), each solved by the Cayley form
// x' = (c + (b . c) b - b x c) / (1 + b^2). a = g + |Omega|^2 r - (Omega . r) Omega + F / m, the
// last two the centrifugal term about the axis.
struct FrameKick {
  double h = 0;
  double gx = 0, gy = 0, gz = 0, ox = 0, oy = 0, oz = 0, o2 = 0;
  double bx = 0, by = 0, bz = 0, inv_b = 1, sx = 0, sy = 0, sz = 0, inv_s = 1;
  double ax = 0, ay = 0, az = 0;  // a point of the axis
  // Without force the kick is linear: v' = M v + K r + k (r the position), w' = S w.
  double M[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1}, K[9] = {}, k[3] = {};
  double S[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};

  FrameKick() = default;
  FrameKick(const EngineOptions& opt, double step) : h(step) {
    gx = opt.gravity.x();
    gy = opt.gravity.y();
    gz = opt.gravity.z();
    ox = opt.frame_omega.x();
    oy = opt.frame_omega.y();
    oz = opt.frame_omega.z();
    o2 = ox * ox + oy * oy + oz * oz;
    bx = h * ox;
    by = h * oy;
    bz = h * oz;
    inv_b = 1 / (1 + bx * bx + by * by + bz * bz);
    sx = 0.5 * bx;
    sy = 0.5 * by;
    sz = 0.5 * bz;
    inv_s = 1 / (1 + sx * sx + sy * sy + sz * sz);
    ax = opt.axis_point.x();
    ay = opt.axis_point.y();
    az = opt.axis_point.z();
    // The Cayley solve as a matrix: C c = (c + (b . c) b - b x c) / (1 + b^2).
    auto cayley = [](const Eigen::Vector3d& bb) {
      Eigen::Matrix3d skew;
      skew << 0, -bb.z(), bb.y(), bb.z(), 0, -bb.x(), -bb.y(), bb.x(), 0;
      const Eigen::Matrix3d c =
          (Eigen::Matrix3d::Identity() + bb * bb.transpose() - skew) / (1 + bb.squaredNorm());
      return std::pair<Eigen::Matrix3d, Eigen::Matrix3d>(c, Eigen::Matrix3d::Identity() - skew);
    };
    const Eigen::Vector3d omega = opt.frame_omega;
    const auto [c, minus_b] = cayley(h * omega);
    const Eigen::Matrix3d a =
        omega.squaredNorm() * Eigen::Matrix3d::Identity() - omega * omega.transpose();
    const Eigen::Matrix3d m = c * minus_b;
    const Eigen::Matrix3d kr = h * c * a;
    const Eigen::Vector3d k0 = h * c * (opt.gravity - a * opt.axis_point);
    const auto [cs, minus_s] = cayley(0.5 * h * omega);
    const Eigen::Matrix3d spin = cs * minus_s;
    for (int row = 0; row < 3; ++row) {
      for (int col = 0; col < 3; ++col) {
        M[3 * row + col] = m(row, col);
        K[3 * row + col] = kr(row, col);
        S[3 * row + col] = spin(row, col);
      }
      k[row] = k0[row];
    }
  }
  // The kick of a particle without force (the same map as Apply with zero force, rounded
  // differently; the kernels use this one for every such particle).
  [[gnu::always_inline]] void ApplyFree(double x, double y, double z, double& vx, double& vy,
                                        double& vz, double& wx, double& wy, double& wz) const {
    const double ux = M[0] * vx + M[1] * vy + M[2] * vz + (K[0] * x + K[1] * y + K[2] * z) + k[0];
    const double uy = M[3] * vx + M[4] * vy + M[5] * vz + (K[3] * x + K[4] * y + K[5] * z) + k[1];
    const double uz = M[6] * vx + M[7] * vy + M[8] * vz + (K[6] * x + K[7] * y + K[8] * z) + k[2];
    vx = ux;
    vy = uy;
    vz = uz;
    const double qx = S[0] * wx + S[1] * wy + S[2] * wz;
    const double qy = S[3] * wx + S[4] * wy + S[5] * wz;
    const double qz = S[6] * wx + S[7] * wy + S[8] * wz;
    wx = qx;
    wy = qy;
    wz = qz;
  }
  // f = F / m and t = h T / I (zeros without force: adding them changes no bit).
  [[gnu::always_inline]] void Apply(double x, double y, double z, double& vx, double& vy,
                                    double& vz, double& wx, double& wy, double& wz, double fx,
                                    double fy, double fz, double tx, double ty, double tz) const {
    const double rx = x - ax, ry = y - ay, rz = z - az;
    const double od = ox * rx + oy * ry + oz * rz;
    const double accx = gx + (o2 * rx - od * ox) + fx;
    const double accy = gy + (o2 * ry - od * oy) + fy;
    const double accz = gz + (o2 * rz - od * oz) + fz;
    const double cx = vx - (by * vz - bz * vy) + h * accx;
    const double cy = vy - (bz * vx - bx * vz) + h * accy;
    const double cz = vz - (bx * vy - by * vx) + h * accz;
    const double bc = bx * cx + by * cy + bz * cz;
    vx = (cx + bc * bx - (by * cz - bz * cy)) * inv_b;
    vy = (cy + bc * by - (bz * cx - bx * cz)) * inv_b;
    vz = (cz + bc * bz - (bx * cy - by * cx)) * inv_b;
    const double dx = wx - (sy * wz - sz * wy) + tx;
    const double dy = wy - (sz * wx - sx * wz) + ty;
    const double dz = wz - (sx * wy - sy * wx) + tz;
    const double sd = sx * dx + sy * dy + sz * dz;
    wx = (dx + sd * sx - (sy * dz - sz * dy)) * inv_s;
    wy = (dy + sd * sy - (sz * dx - sx * dz)) * inv_s;
    wz = (dz + sd * sz - (sx * dy - sy * dx)) * inv_s;
  }
};

// One kick of h for particle i: v += h (F/m + g + frame terms), w += h T/I (with the Coriolis
// terms by the implicit midpoint rule). Shared by the separate kick and the fused kick-drift pass
// so that both give the same bits.
struct Kicker {
  double h = 0, gx = 0, gy = 0, gz = 0;
  bool rotating = false;
  FrameKick frame;
  double *VX, *VY, *VZ, *WX, *WY, *WZ;
  const double *FX, *FY, *FZ, *TX, *TY, *TZ, *IM, *II, *X, *Y, *Z;

  // Without force and torque (has_force 0) the kick is gravity only, the same bits as with
  // zero forces: v + h g + h 0 = v + h g, w + h 0 = w.
  void Plain(int i, bool with_force) const {
    double vx = VX[i] + h * gx, vy = VY[i] + h * gy, vz = VZ[i] + h * gz;
    if (with_force) {
      const double im = IM[i], ii = II[i];
      vx += h * FX[i] * im;
      vy += h * FY[i] * im;
      vz += h * FZ[i] * im;
      WX[i] += h * TX[i] * ii;
      WY[i] += h * TY[i] * ii;
      WZ[i] += h * TZ[i] * ii;
    }
    VX[i] = vx;
    VY[i] = vy;
    VZ[i] = vz;
  }
  // The kick of a particle with a force (those without take the frame kernels).
  void Rotating(int i) const {
    const double im = IM[i], hi = h * II[i];
    frame.Apply(X[i], Y[i], Z[i], VX[i], VY[i], VZ[i], WX[i], WY[i], WZ[i], FX[i] * im, FY[i] * im,
                FZ[i] * im, hi * TX[i], hi * TY[i], hi * TZ[i]);
  }
};

}  // namespace

namespace {
Kicker MakeKicker(const EngineOptions& opt, double h, std::vector<double>& vx,
                  std::vector<double>& vy, std::vector<double>& vz, std::vector<double>& wx,
                  std::vector<double>& wy, std::vector<double>& wz, const std::vector<double>& fx,
                  const std::vector<double>& fy, const std::vector<double>& fz,
                  const std::vector<double>& tx, const std::vector<double>& ty,
                  const std::vector<double>& tz, const std::vector<double>& inv_mass,
                  const std::vector<double>& inv_inertia, const std::vector<double>& x,
                  const std::vector<double>& y, const std::vector<double>& z) {
  Kicker k;
  k.h = h;
  k.gx = opt.gravity.x();
  k.gy = opt.gravity.y();
  k.gz = opt.gravity.z();
  k.rotating = opt.frame_omega.squaredNorm() > 0;
  k.frame = FrameKick(opt, h);
  k.VX = vx.data();
  k.VY = vy.data();
  k.VZ = vz.data();
  k.WX = wx.data();
  k.WY = wy.data();
  k.WZ = wz.data();
  k.FX = fx.data();
  k.FY = fy.data();
  k.FZ = fz.data();
  k.TX = tx.data();
  k.TY = ty.data();
  k.TZ = tz.data();
  k.IM = inv_mass.data();
  k.II = inv_inertia.data();
  k.X = x.data();
  k.Y = y.data();
  k.Z = z.data();
  return k;
}
}  // namespace

void Engine::Impl::ThrowNonFinite() {
  for (std::size_t i = 0; i < n(); ++i) {
    if (!std::isfinite(x[i] + y[i] + z[i] + vx[i] + vy[i] + vz[i] + wx[i] + wy[i] + wz[i])) {
      throw InputError("dem: particle id " + std::to_string(id[i]) +
                       " has a non-finite position, velocity or spin at step " +
                       std::to_string(step) + " (t = " + Fmt(time) +
                       " s); the time step is probably too large for the stiffness");
    }
  }
  CHUTELAB_CHECK(false, "non-finite state reported but not found");
}

namespace {

// The arrays and constants of the kick-and-drift kernels (Kicks, below).
struct GravityDrift {
  double *X, *Y, *Z, *UX, *UY, *UZ, *WX, *WY, *WZ;
  const std::uint8_t* HF;
  double dt;
  double hg[3], hg2[3], drift[3], lo[3], hi[3];
  bool check_z;
  FrameKick frame;  // for the frame kernels
  // Up to four removal half-spaces (the others never hold a particle): (r - point) . normal > 0.
  double sink_point[4][3] = {}, sink_normal[4][3] = {};
};

struct DriftMaxima {
  double v2 = 0, u2 = 0;  // speed, and speed relative to the drift
  double finite_sum = 0;  // non-finite if any position or velocity is
  double leaving = 0;     // particles out of the box
  void Merge(const DriftMaxima& o) {
    v2 = std::max(v2, o.v2);
    u2 = std::max(u2, o.u2);
    finite_sum += o.finite_sum;
    leaving += o.leaving;
  }
};

// The kicks of the particles without force (has_force 0; the others were kicked already) over
// [begin, end): gravity only (kFrame false: v + h g, kKicks = 1 and the second kick in hg2), or
// kKicks kicks in the rotating frame (FrameKick::ApplyFree); then, with kDrift, the drift of
// all and the checks: speeds, finiteness, and the particles outside the box or, in the frame
// kernel, beyond up to four sinks. Kick (the closing half kick of velocity Verlet) uses the same
// kernels, so a particle's kicks are the same bits however the steps are split into Step calls.
template <bool kFrame, int kKicks, bool kDrift>
[[gnu::always_inline]] inline DriftMaxima Kicks(const GravityDrift& g, int begin, int end) {
  double* __restrict X = g.X;
  double* __restrict Y = g.Y;
  double* __restrict Z = g.Z;
  double* __restrict UX = g.UX;
  double* __restrict UY = g.UY;
  double* __restrict UZ = g.UZ;
  double* __restrict WX = g.WX;
  double* __restrict WY = g.WY;
  double* __restrict WZ = g.WZ;
  const std::uint8_t* __restrict HF = g.HF;
  const FrameKick kick = g.frame;
  const double dt = g.dt;
  const double hgx = g.hg[0], hgy = g.hg[1], hgz = g.hg[2];
  const double hgx2 = g.hg2[0], hgy2 = g.hg2[1], hgz2 = g.hg2[2];
  const double drift_x = g.drift[0], drift_y = g.drift[1], drift_z = g.drift[2];
  const double lox = g.lo[0], loy = g.lo[1], loz = g.lo[2];
  const double hix = g.hi[0], hiy = g.hi[1], hiz = g.hi[2];
  const double check_z = g.check_z ? 1.0 : 0.0;
  double max_v2 = 0, max_u2 = 0, finite_sum = 0, leaving = 0;
#pragma omp simd reduction(max : max_v2, max_u2) reduction(+ : finite_sum, leaving)
  for (int i = begin; i < end; ++i) {
    const double x = X[i], y = Y[i], z = Z[i];
    double vx = UX[i], vy = UY[i], vz = UZ[i];
    const bool done = HF[i] != 0;
    double spin = 0;
    if constexpr (kFrame) {
      double wx = WX[i], wy = WY[i], wz = WZ[i];
      double kvx = vx, kvy = vy, kvz = vz, kwx = wx, kwy = wy, kwz = wz;
      for (int n = 0; n < kKicks; ++n) kick.ApplyFree(x, y, z, kvx, kvy, kvz, kwx, kwy, kwz);
      vx = done ? vx : kvx;
      vy = done ? vy : kvy;
      vz = done ? vz : kvz;
      wx = done ? wx : kwx;
      wy = done ? wy : kwy;
      wz = done ? wz : kwz;
      WX[i] = wx;
      WY[i] = wy;
      WZ[i] = wz;
      spin = wx + wy + wz;
    } else {
      double gx = vx + hgx, gy = vy + hgy, gz = vz + hgz;
      gx += hgx2;
      gy += hgy2;
      gz += hgz2;
      vx = done ? vx : gx;
      vy = done ? vy : gy;
      vz = done ? vz : gz;
    }
    UX[i] = vx;
    UY[i] = vy;
    UZ[i] = vz;
    if constexpr (kDrift) {
      const double px = x + dt * vx, py = y + dt * vy, pz = z + dt * vz;
      X[i] = px;
      Y[i] = py;
      Z[i] = pz;
      finite_sum += px + py + pz + vx + vy + vz + spin;
      max_v2 = std::max(max_v2, vx * vx + vy * vy + vz * vz);
      const double rx = vx - drift_x, ry = vy - drift_y, rz = vz - drift_z;
      max_u2 = std::max(max_u2, rx * rx + ry * ry + rz * rz);
      const double out_xy = (px < lox) | (px >= hix) | (py < loy) | (py >= hiy) ? 1.0 : 0.0;
      const double out_z = (pz < loz) | (pz >= hiz) ? check_z : 0.0;
      double out = std::max(out_xy, out_z);
      if constexpr (kFrame) {
        for (int s = 0; s < 4; ++s) {
          const double* q = g.sink_point[s];
          const double* n = g.sink_normal[s];
          const double beyond = (px - q[0]) * n[0] + (py - q[1]) * n[1] + (pz - q[2]) * n[2];
          out = std::max(out, beyond > 0 ? 1.0 : 0.0);
        }
      }
      leaving += out;  // each particle outside once
    } else {
      finite_sum += vx + vy + vz + spin;
    }
  }
  DriftMaxima m;
  m.v2 = max_v2;
  m.u2 = max_u2;
  m.finite_sum = finite_sum;
  m.leaving = leaving;
  return m;
}

// The instances, each with a clone for AVX2 machines chosen at run time.
#define CHUTELAB_DEM_KERNEL(name, frame, kicks, drift)                          \
  __attribute__((target_clones("arch=x86-64-v3", "default"))) DriftMaxima name( \
      const GravityDrift& g, int begin, int end) {                              \
    return Kicks<frame, kicks, drift>(g, begin, end);                           \
  }
CHUTELAB_DEM_KERNEL(GravityKickAndDrift, false, 1, true)
CHUTELAB_DEM_KERNEL(FrameKicksAndDrift1, true, 1, true)
CHUTELAB_DEM_KERNEL(FrameKicksAndDrift2, true, 2, true)
CHUTELAB_DEM_KERNEL(FrameKickOnly, true, 1, false)
#undef CHUTELAB_DEM_KERNEL

// The kernels' arrays and constants for `kicks` kicks of h and the drift of this step.
GravityDrift MakeDrift(Engine::Impl& d, const Kicker& kicker, int kicks, double h) {
  GravityDrift g;
  g.X = d.x.data();
  g.Y = d.y.data();
  g.Z = d.z.data();
  g.UX = d.vx.data();
  g.UY = d.vy.data();
  g.UZ = d.vz.data();
  g.WX = d.wx.data();
  g.WY = d.wy.data();
  g.WZ = d.wz.data();
  g.HF = d.has_force.data();
  g.dt = d.opt.dt;
  for (int k = 0; k < 3; ++k) {
    const double hg = kicker.h * Eigen::Vector3d(kicker.gx, kicker.gy, kicker.gz)[k];
    g.hg[k] = hg;
    // The second kick adds h g again, or an exact zero (the same bits, and no branch).
    g.hg2[k] = kicks == 2 ? hg : 0.0;
    g.drift[k] = d.drift_velocity[k];
    g.lo[k] = d.opt.box_lo[k];
    g.hi[k] = d.opt.box_hi[k];
  }
  g.check_z = !d.opt.periodic_z;
  g.frame = FrameKick(d.opt, h);
  for (std::size_t s = 0; s < std::min<std::size_t>(4, d.sinks.size()); ++s) {
    for (int k = 0; k < 3; ++k) {
      g.sink_point[s][k] = d.sinks[s].point[k];
      g.sink_normal[s][k] = d.sinks[s].normal[k];
    }
  }
  return g;
}

}  // namespace

void Engine::Impl::Kick(double h) {
  // The same kicks as KickDriftAndCheck gives each particle (see FrameKicks).
  const Kicker k = MakeKicker(opt, h, vx, vy, vz, wx, wy, wz, fx, fy, fz, tx, ty, tz, inv_mass,
                              inv_inertia, x, y, z);
  const std::uint8_t* HF = has_force.data();
  Partition();
  const int np = static_cast<int>(parts.size());
  const bool gravity_only = !k.rotating && sinks.empty();
  const GravityDrift g = MakeDrift(*this, k, 1, h);
#pragma omp parallel num_threads(np)
  for (int p = omp_get_thread_num(); p < np; p += omp_get_num_threads()) {
    const int begin = part_begin[p], end = part_begin[p + 1];
    if (gravity_only) {
      for (int i = begin; i < end; ++i) k.Plain(i, HF[i] != 0);
      continue;
    }
    if (zero_all) {
      for (int i = begin; i < end; ++i) k.rotating ? k.Rotating(i) : k.Plain(i, true);
    } else {
      for (const int i : parts[p].dirty) k.rotating ? k.Rotating(i) : k.Plain(i, true);
    }
    FrameKickOnly(g, begin, end);
  }
}

void Engine::Impl::KickDriftAndCheck(int kicks, double h) {
  const double start = omp_get_wtime();
  const int count = static_cast<int>(n());
  const double dt = opt.dt;
  const Kicker kicker = MakeKicker(opt, h, vx, vy, vz, wx, wy, wz, fx, fy, fz, tx, ty, tz, inv_mass,
                                   inv_inertia, x, y, z);
  const double* X = x.data();
  const double* Y = y.data();
  const double* Z = z.data();
  const double* WX = wx.data();
  const double* WY = wy.data();
  const double* WZ = wz.data();
  const int nsink = static_cast<int>(sinks.size());
  const Sink* SK = sinks.data();
  const Eigen::Vector3d lo = opt.box_lo, hi = opt.box_hi;
  const bool rotating = kicker.rotating;
  // Displacement from the drifting reference; speed, and speed relative to the drift.
  double max_v2 = 0, max_u2 = 0;
  int bad = 0;
  std::int64_t leaving = 0;
  Partition();
  const int np = static_cast<int>(parts.size());
  const GravityDrift g = MakeDrift(*this, kicker, kicks, h);
  // Without rotation or sinks: the gravity-only kernel. Otherwise the frame kernel, and the sinks
  // checked after it. Either way the particles with a force (few, in the dirty lists) get their
  // kicks first, and the kernel leaves them as they are. A non-finite value anywhere makes the
  // sum non-finite.
  const bool gravity_only = !rotating && nsink == 0;
  DriftMaxima m;
#pragma omp parallel num_threads(np)
  {
    const int t = omp_get_thread_num(), nt = omp_get_num_threads();
    DriftMaxima mine;
    for (int k = t; k < np; k += nt) {
      const double part_start = omp_get_wtime();
      const int begin = part_begin[k], end = part_begin[k + 1];
      double spins = 0;  // without rotation, spins change only with a torque
      auto kick = [&](int i) {
        for (int m_kick = 0; m_kick < kicks; ++m_kick) {
          rotating ? kicker.Rotating(i) : kicker.Plain(i, true);
        }
        spins += WX[i] + WY[i] + WZ[i];
      };
      if (zero_all) {
        for (int i = begin; i < end; ++i) kick(i);  // every particle may hold a force
      } else {
        for (const int i : parts[k].dirty) kick(i);
      }
      if (gravity_only) {
        mine.Merge(GravityKickAndDrift(g, begin, end));
      } else {
        DriftMaxima part =
            kicks == 2 ? FrameKicksAndDrift2(g, begin, end) : FrameKicksAndDrift1(g, begin, end);
        if (nsink > 4) {
          // The kernel checks four sinks: count again with all of them (each particle once).
          part.leaving = 0;
          for (int i = begin; i < end; ++i) {
            const Eigen::Vector3d r(X[i], Y[i], Z[i]);
            bool out = r.x() < lo.x() || r.x() >= hi.x() || r.y() < lo.y() || r.y() >= hi.y() ||
                       (!opt.periodic_z && (r.z() < lo.z() || r.z() >= hi.z()));
            for (int s = 0; s < nsink && !out; ++s) {
              out = (r - SK[s].point).dot(SK[s].normal) > 0;
            }
            part.leaving += out ? 1.0 : 0.0;
          }
        }
        mine.Merge(part);
      }
      mine.finite_sum += spins;
      parts[k].busy += omp_get_wtime() - part_start;
    }
#pragma omp critical
    m.Merge(mine);
  }
  max_v2 = m.v2;
  max_u2 = m.u2;
  leaving = std::llround(m.leaving);
  if (!std::isfinite(m.finite_sum)) bad = 1;
  time += dt;
  ++step;
  stats.seconds.integrate += omp_get_wtime() - start;
  if (bad) ThrowNonFinite();
  // Those counted already stay outside (they move on); more outside means new ones left. A
  // crowd of leavers is removed at once, the others at the next rebuild or at the end of Step.
  if (leaving > pending_gone) {
    MarkLeaving();
    if (pending_gone > std::max<std::int64_t>(64, count / 32)) need_rebuild = true;
  }
  const double half_skin = 0.5 * opt.skin;
  moved_since_active += dt * std::sqrt(max_u2);
  moved_since_walls += dt * std::sqrt(max_v2);
  moved_since_rebuild += dt * std::sqrt(max_v2);
  deviation_bound += dt * std::sqrt(max_u2);
  if (deviation_bound > half_skin) {
    deviation_bound = MaxDeviation();
    if (deviation_bound > half_skin) need_rebuild = true;
  }
  // Positions are wrapped into a periodic box at rebuilds: one at least every ten skins.
  if (opt.periodic_z && moved_since_rebuild > 10 * opt.skin) need_rebuild = true;
  if (need_rebuild) Rebuild();
}

double Engine::Impl::MaxDeviation() const {
  // The reference positions drift with drift_velocity from the rebuild.
  const double tau = static_cast<double>(step - rebuild_step) * opt.dt;
  const double sx = drift_velocity.x() * tau, sy = drift_velocity.y() * tau,
               sz = drift_velocity.z() * tau;
  const int count = static_cast<int>(n());
  const double* X = x.data();
  const double* Y = y.data();
  const double* Z = z.data();
  const double* X0 = x0.data();
  const double* Y0 = y0.data();
  const double* Z0 = z0.data();
  double max_d2 = 0;
#pragma omp parallel for simd schedule(static) if (count > opt.parallel_min_particles) \
    reduction(max                                                                      \
              : max_d2)
  for (int i = 0; i < count; ++i) {
    const double dx = X[i] - (X0[i] + sx), dy = Y[i] - (Y0[i] + sy), dz = Z[i] - (Z0[i] + sz);
    max_d2 = std::max(max_d2, dx * dx + dy * dy + dz * dz);
  }
  return std::sqrt(max_d2);
}

void Engine::Impl::MarkLeaving() {
  const std::size_t count = n();
  const Eigen::Vector3d lo = opt.box_lo, hi = opt.box_hi;
  for (std::size_t i = 0; i < count; ++i) {
    if (gone[i]) continue;
    const Eigen::Vector3d r(x[i], y[i], z[i]);
    int sink = -1;
    for (std::size_t k = 0; k < sinks.size() && sink < 0; ++k) {
      if ((r - sinks[k].point).dot(sinks[k].normal) > 0) sink = static_cast<int>(k);
    }
    bool out = r.x() < lo.x() || r.x() >= hi.x() || r.y() < lo.y() || r.y() >= hi.y();
    if (!opt.periodic_z) out = out || r.z() < lo.z() || r.z() >= hi.z();
    if (sink >= 0) {
      ++sink_counts[sink].particles;
      sink_counts[sink].mass += mass[i];
    } else if (out) {
      ++stats.escaped;
    } else {
      continue;
    }
    gone[i] = 1;
    ++pending_gone;
  }
}

void Engine::Impl::RemoveGone() {
  // History of the surviving pairs is carried by ids through the rebuild that follows.
  const std::size_t count = n();
  const std::vector<std::uint8_t> drop = gone;  // gone is compacted with the others
  ForEachPerParticleArray([&](auto& v, std::size_t stride) {
    std::size_t k = 0;
    for (std::size_t i = 0; i < count; ++i) {
      if (drop[i]) continue;
      if (k != i) std::copy_n(v.begin() + i * stride, stride, v.begin() + k * stride);
      ++k;
    }
    v.resize(k * stride);
  });
  pending_gone = 0;
}

// ----------------------------------------------------------------------------------------------

Engine::Engine(const EngineOptions& options, std::vector<Wall> walls, std::vector<Sink> sinks)
    : impl_(std::make_unique<Impl>()) {
  std::string why;
  if (!options.IsValid(&why)) throw InputError(why);
  for (const Wall& wall : walls) {
    if (wall.kind == Wall::Kind::kPlane && std::abs(wall.normal.norm() - 1) > 1e-9) {
      throw InputError("dem wall '" + wall.name + "': the normal must be a unit vector");
    }
    if (wall.kind != Wall::Kind::kPlane && !(wall.radius > 0)) {
      throw InputError("dem wall '" + wall.name + "': radius must be positive");
    }
  }
  auto& d = *impl_;
  d.opt = options;
  d.walls = std::move(walls);
  d.sinks = std::move(sinks);
  for (Sink& sink : d.sinks) {
    sink.normal.normalize();
    d.sink_counts.push_back(SinkCount{sink.name, 0, 0});
  }
  d.pp =
      MakeCoef(options.particle_particle, options.k_n_particle, "dem.contact.particle_particle.");
  d.pw = MakeCoef(options.particle_wall, options.k_n_wall, "dem.contact.particle_wall.");
}

Engine::~Engine() = default;
Engine::Engine(Engine&&) noexcept = default;
Engine& Engine::operator=(Engine&&) noexcept = default;

bool Engine::IsFree(const Eigen::Vector3d& position, double radius, double gap) const {
  const auto& d = *impl_;
  for (std::size_t i = 0; i < d.n(); ++i) {
    const double dx = d.x[i] - position.x(), dy = d.y[i] - position.y(), dz = d.z[i] - position.z();
    const double rs = d.rad[i] + radius + gap;
    if (dx * dx + dy * dy + dz * dz < rs * rs) return false;
  }
  return true;
}

void Engine::AddParticles(const std::vector<ParticleState>& particles, bool check_overlap) {
  auto& d = *impl_;
  if (particles.empty()) return;
  double r_max = d.max_radius;
  for (const ParticleState& p : particles) {
    const std::string who = "dem: particle id " + std::to_string(p.id);
    if (!(p.radius > 0) || !std::isfinite(p.radius)) {
      throw InputError(who + ": radius = " + Fmt(p.radius) + " must be positive");
    }
    if (!(p.density > 0) || !std::isfinite(p.density)) {
      throw InputError(who + ": density = " + Fmt(p.density) + " must be positive");
    }
    if (!p.position.allFinite() || !p.velocity.allFinite() || !p.omega.allFinite()) {
      throw InputError(who + ": position, velocity and spin must be finite");
    }
    for (int k = 0; k < 3; ++k) {
      if (k == 2 && d.opt.periodic_z) continue;
      if (p.position[k] < d.opt.box_lo[k] || p.position[k] >= d.opt.box_hi[k]) {
        throw InputError(who + ": position is outside the domain box");
      }
    }
    r_max = std::max(r_max, p.radius);
  }
  if (check_overlap) {
    // Candidates: the new particles and the old ones near them, swept along x.
    Eigen::Vector3d lo = particles[0].position, hi = lo;
    for (const auto& p : particles) {
      lo = lo.cwiseMin(p.position);
      hi = hi.cwiseMax(p.position);
    }
    lo.array() -= 2 * r_max;
    hi.array() += 2 * r_max;
    struct Item {
      double x, y, z, r;
      std::int64_t id;
      bool is_new;
    };
    std::vector<Item> items;
    for (std::size_t i = 0; i < d.n(); ++i) {
      if (d.x[i] >= lo.x() && d.x[i] <= hi.x() && d.y[i] >= lo.y() && d.y[i] <= hi.y() &&
          (d.opt.periodic_z || (d.z[i] >= lo.z() && d.z[i] <= hi.z()))) {
        items.push_back({d.x[i], d.y[i], d.z[i], d.rad[i], d.id[i], false});
      }
    }
    for (const auto& p : particles) {
      items.push_back({p.position.x(), p.position.y(), p.position.z(), p.radius, p.id, true});
    }
    std::sort(items.begin(), items.end(), [](const Item& a, const Item& b) { return a.x < b.x; });
    for (std::size_t a = 0; a < items.size(); ++a) {
      for (std::size_t b = a + 1; b < items.size() && items[b].x - items[a].x < 2 * r_max; ++b) {
        if (!items[a].is_new && !items[b].is_new) continue;
        const double dx = items[a].x - items[b].x, dy = items[a].y - items[b].y,
                     dz = items[a].z - items[b].z;
        const double rs = items[a].r + items[b].r;
        if (dx * dx + dy * dy + dz * dz < rs * rs) {
          throw InputError("dem: inserting particle id " + std::to_string(items[a].id) +
                           " overlaps particle id " + std::to_string(items[b].id) + " (distance " +
                           Fmt(std::sqrt(dx * dx + dy * dy + dz * dz)) + " m < " + Fmt(rs) + " m)");
        }
      }
    }
  }
  const std::size_t nw = d.walls.size();
  for (const ParticleState& p : particles) {
    const double m = p.density * 4.0 / 3.0 * std::numbers::pi * p.radius * p.radius * p.radius;
    d.x.push_back(p.position.x());
    d.y.push_back(p.position.y());
    d.z.push_back(p.position.z());
    d.vx.push_back(p.velocity.x());
    d.vy.push_back(p.velocity.y());
    d.vz.push_back(p.velocity.z());
    d.wx.push_back(p.omega.x());
    d.wy.push_back(p.omega.y());
    d.wz.push_back(p.omega.z());
    for (auto* v : {&d.fx, &d.fy, &d.fz, &d.tx, &d.ty, &d.tz, &d.diss}) v->push_back(0);
    d.x0.push_back(p.position.x());
    d.y0.push_back(p.position.y());
    d.z0.push_back(p.position.z());
    d.rad.push_back(p.radius);
    d.mass.push_back(m);
    d.inv_mass.push_back(1 / m);
    d.inv_inertia.push_back(1 / (0.4 * m * p.radius * p.radius));  // solid sphere
    d.density.push_back(p.density);
    d.id.push_back(p.id);
    d.tracer.push_back(p.tracer ? 1 : 0);
    d.gone.push_back(0);
    for (std::size_t w = 0; w < nw; ++w) {
      for (int k = 0; k < 3; ++k) d.wall_shear.push_back(0);
      d.wall_touch.push_back(0);
    }
  }
  d.max_radius = r_max;
  d.CheckTimeStep();
  // New particles keep the history of the old ones; the list is rebuilt before the next step.
  const std::vector<HistoryEntry> history = d.CollectHistory();
  d.Rebuild(&history);
}

void Engine::Step(std::int64_t steps) {
  auto& d = *impl_;
  if (steps <= 0) return;
  const double dt = d.opt.dt;
  if (d.opt.integrator == Integrator::kSymplecticEuler) {
    for (std::int64_t s = 0; s < steps; ++s) {
      if (d.need_rebuild) d.Rebuild();
      d.ComputeForces();
      d.KickDriftAndCheck(1, dt);
      ++d.stats.steps;
    }
    if (d.pending_gone > 0) d.Rebuild();  // between calls, no particle that left remains
    return;
  }
  // Velocity Verlet: the closing half kick of a step and the opening one of the next use the
  // same forces, so they run in one pass with the drift (the same operations as kick, kick,
  // drift). A Step() call ends with its closing half kick, so the state between calls is the same
  // whatever the split.
  if (d.need_rebuild) d.Rebuild();
  if (!d.forces_valid) d.ComputeForces();
  for (std::int64_t s = 0; s < steps; ++s) {
    d.KickDriftAndCheck(s == 0 ? 1 : 2, 0.5 * dt);
    d.ComputeForces();
    ++d.stats.steps;
  }
  d.Kick(0.5 * dt);
  if (d.pending_gone > 0) d.Rebuild();  // between calls, no particle that left remains
}

void Engine::Rebuild() { impl_->Rebuild(); }

std::size_t Engine::size() const { return impl_->n(); }
double Engine::time() const { return impl_->time; }
std::int64_t Engine::step() const { return impl_->step; }

ParticleState Engine::Particle(std::size_t i) const {
  const auto& d = *impl_;
  CHUTELAB_CHECK(i < d.n(), "particle index");
  ParticleState p;
  p.position = {d.x[i], d.y[i], d.z[i]};
  p.velocity = {d.vx[i], d.vy[i], d.vz[i]};
  p.omega = {d.wx[i], d.wy[i], d.wz[i]};
  p.radius = d.rad[i];
  p.density = d.density[i];
  p.id = d.id[i];
  p.tracer = d.tracer[i] != 0;
  return p;
}

std::vector<ParticleState> Engine::Particles() const {
  std::vector<ParticleState> out;
  out.reserve(size());
  for (std::size_t i = 0; i < size(); ++i) out.push_back(Particle(i));
  return out;
}

void Engine::SetParticle(std::size_t i, const ParticleState& p) {
  auto& d = *impl_;
  CHUTELAB_CHECK(i < d.n(), "particle index");
  d.x[i] = p.position.x();
  d.y[i] = p.position.y();
  d.z[i] = p.position.z();
  d.vx[i] = p.velocity.x();
  d.vy[i] = p.velocity.y();
  d.vz[i] = p.velocity.z();
  d.wx[i] = p.omega.x();
  d.wy[i] = p.omega.y();
  d.wz[i] = p.omega.z();
  d.need_rebuild = true;
  d.forces_valid = false;
}

const std::vector<double>& Engine::x() const { return impl_->x; }
const std::vector<double>& Engine::y() const { return impl_->y; }
const std::vector<double>& Engine::z() const { return impl_->z; }
const std::vector<double>& Engine::vx() const { return impl_->vx; }
const std::vector<double>& Engine::vy() const { return impl_->vy; }
const std::vector<double>& Engine::vz() const { return impl_->vz; }
const std::vector<double>& Engine::radius() const { return impl_->rad; }
const std::vector<double>& Engine::mass() const { return impl_->mass; }
const std::vector<std::int64_t>& Engine::id() const { return impl_->id; }
const EngineStats& Engine::stats() const { return impl_->stats; }
const std::vector<SinkCount>& Engine::sink_counts() const { return impl_->sink_counts; }
const EngineOptions& Engine::options() const { return impl_->opt; }
const std::vector<Wall>& Engine::walls() const { return impl_->walls; }

EnergyReport Engine::Energies() const {
  const auto& d = *impl_;
  EnergyReport e;
  const Eigen::Vector3d omega = d.opt.frame_omega;
  for (std::size_t i = 0; i < d.n(); ++i) {
    const double m = d.mass[i];
    e.kinetic += 0.5 * m * (d.vx[i] * d.vx[i] + d.vy[i] * d.vy[i] + d.vz[i] * d.vz[i]);
    e.rotational +=
        0.5 / d.inv_inertia[i] * (d.wx[i] * d.wx[i] + d.wy[i] * d.wy[i] + d.wz[i] * d.wz[i]);
    const Eigen::Vector3d r(d.x[i], d.y[i], d.z[i]);
    e.potential +=
        -m * d.opt.gravity.dot(r) - 0.5 * m * omega.cross(r - d.opt.axis_point).squaredNorm();
  }
  const double len_z = d.opt.box_hi.z() - d.opt.box_lo.z();
  for (std::size_t i = 0; i < d.n() && !d.nbr_start.empty(); ++i) {
    for (int p = d.nbr_start[i]; p < d.nbr_start[i + 1]; ++p) {
      const int j = d.nbr[p];
      const double dx = d.x[i] - d.x[j], dy = d.y[i] - d.y[j];
      double dz = d.z[i] - d.z[j];
      if (d.opt.periodic_z) dz -= len_z * std::nearbyint(dz / len_z);
      const double delta = d.rad[i] + d.rad[j] - std::sqrt(dx * dx + dy * dy + dz * dz);
      if (delta > 0) e.elastic += 0.5 * d.pp.k_n * delta * delta;
      if (d.touching[p]) {
        const double* s = &d.shear[3 * p];
        e.elastic += 0.5 * d.pp.k_t * (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]);
      }
    }
  }
  const std::size_t nw = d.walls.size();
  for (std::size_t i = 0; i < d.n(); ++i) {
    for (std::size_t w = 0; w < nw; ++w) {
      const Wall& wall = d.walls[w];
      double gap = 0;
      if (wall.kind == Wall::Kind::kPlane) {
        gap = (Eigen::Vector3d(d.x[i], d.y[i], d.z[i]) - wall.point).dot(wall.normal);
      } else {
        const double ax = d.x[i] - wall.point.x(), ay = d.y[i] - wall.point.y();
        if (wall.kind == Wall::Kind::kSemiCylinder && ay > 0) {
          const double ex = ax - (ax >= 0 ? wall.radius : -wall.radius);
          gap = std::sqrt(ex * ex + ay * ay);
        } else {
          gap = wall.radius - std::sqrt(ax * ax + ay * ay);
        }
      }
      const double delta = d.rad[i] - gap;
      if (delta > 0 && delta < 2 * d.rad[i]) e.elastic += 0.5 * d.pw.k_n * delta * delta;
      if (d.wall_touch[i * nw + w]) {
        const double* s = &d.wall_shear[(i * nw + w) * 3];
        e.elastic += 0.5 * d.pw.k_t * (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]);
      }
    }
  }
  e.dissipated = d.dissipated;
  return e;
}

void Engine::Save(H5File& file, const std::string& group) const {
  const auto& d = *impl_;
  const std::uint64_t count = d.n();
  auto pack3 = [&](const std::vector<double>& a, const std::vector<double>& b,
                   const std::vector<double>& c) {
    std::vector<double> out(3 * count);
    for (std::size_t i = 0; i < count; ++i) {
      out[3 * i] = a[i];
      out[3 * i + 1] = b[i];
      out[3 * i + 2] = c[i];
    }
    return out;
  };
  file.Write(group + "/position", pack3(d.x, d.y, d.z), {count, 3});
  file.Write(group + "/velocity", pack3(d.vx, d.vy, d.vz), {count, 3});
  file.Write(group + "/omega", pack3(d.wx, d.wy, d.wz), {count, 3});
  file.Write(group + "/force", pack3(d.fx, d.fy, d.fz), {count, 3});
  file.Write(group + "/torque", pack3(d.tx, d.ty, d.tz), {count, 3});
  file.Write(group + "/radius", d.rad, {count});
  file.Write(group + "/density", d.density, {count});
  file.Write(group + "/id", d.id, {count});
  file.Write(group + "/tracer", d.tracer, {count});
  file.Write(group + "/wall_shear", d.wall_shear, {count, d.walls.size(), 3});
  file.Write(group + "/wall_touch", d.wall_touch, {count, d.walls.size()});
  const std::vector<HistoryEntry> history = d.CollectHistory();
  std::vector<std::int64_t> ids(2 * history.size());
  std::vector<double> springs(3 * history.size());
  for (std::size_t k = 0; k < history.size(); ++k) {
    ids[2 * k] = history[k].a;
    ids[2 * k + 1] = history[k].b;
    for (int c = 0; c < 3; ++c) springs[3 * k + c] = history[k].s[c];
  }
  file.Write(group + "/pair_ids", ids, {history.size(), 2});
  file.Write(group + "/pair_spring", springs, {history.size(), 3});
  std::vector<std::int64_t> sink_particles;
  std::vector<double> sink_mass;
  for (const auto& s : d.sink_counts) {
    sink_particles.push_back(s.particles);
    sink_mass.push_back(s.mass);
  }
  file.Write(group + "/sink_particles", sink_particles, {sink_particles.size()});
  file.Write(group + "/sink_mass", sink_mass, {sink_mass.size()});
  file.SetAttribute(group, "time", d.time);
  file.SetAttribute(group, "step", static_cast<std::int64_t>(d.step));
  file.SetAttribute(group, "escaped", static_cast<std::int64_t>(d.stats.escaped));
  file.SetAttribute(group, "dissipated", d.dissipated);
  file.SetAttribute(group, "forces_valid", static_cast<std::int64_t>(d.forces_valid));
}

void Engine::Load(const H5File& file, const std::string& group) {
  auto& d = *impl_;
  const auto position = file.Read<double>(group + "/position");
  const auto velocity = file.Read<double>(group + "/velocity");
  const auto omega = file.Read<double>(group + "/omega");
  const auto force = file.Read<double>(group + "/force");
  const auto torque = file.Read<double>(group + "/torque");
  const auto radius = file.Read<double>(group + "/radius");
  const auto density = file.Read<double>(group + "/density");
  const auto ids = file.Read<std::int64_t>(group + "/id");
  const auto tracer = file.Read<std::uint8_t>(group + "/tracer");
  const auto wall_shear = file.Read<double>(group + "/wall_shear");
  const auto wall_touch = file.Read<std::uint8_t>(group + "/wall_touch");
  const std::size_t count = radius.size();
  if (position.size() != 3 * count || ids.size() != count ||
      wall_touch.size() != count * d.walls.size()) {
    throw InputError(file.path() + ": checkpoint " + group +
                     " does not match this scene (particle or wall count)");
  }
  std::vector<ParticleState> particles(count);
  for (std::size_t i = 0; i < count; ++i) {
    auto& p = particles[i];
    p.position = {position.data[3 * i], position.data[3 * i + 1], position.data[3 * i + 2]};
    p.velocity = {velocity.data[3 * i], velocity.data[3 * i + 1], velocity.data[3 * i + 2]};
    p.omega = {omega.data[3 * i], omega.data[3 * i + 1], omega.data[3 * i + 2]};
    p.radius = radius.data[i];
    p.density = density.data[i];
    p.id = ids.data[i];
    p.tracer = tracer.data[i] != 0;
  }
  // Rebuild from scratch in the saved order, then restore histories and forces.
  const EngineOptions opt = d.opt;
  std::vector<Wall> walls = d.walls;
  std::vector<Sink> sinks = d.sinks;
  *this = Engine(opt, walls, sinks);
  auto& e = *impl_;
  e.time = file.GetDoubleAttribute(group, "time");
  e.step = file.GetIntAttribute(group, "step");
  e.stats.escaped = file.GetIntAttribute(group, "escaped");
  e.dissipated = file.GetDoubleAttribute(group, "dissipated");
  AddParticles(particles, /*check_overlap=*/false);
  // AddParticles rebuilt (and re-sorted); restore per-particle history by id.
  std::vector<std::size_t> slot_of(count);
  {
    std::vector<std::pair<std::int64_t, std::size_t>> by_id(count);
    for (std::size_t k = 0; k < count; ++k) by_id[k] = {ids.data[k], k};
    std::sort(by_id.begin(), by_id.end());
    for (std::size_t i = 0; i < count; ++i) {
      auto it = std::lower_bound(by_id.begin(), by_id.end(),
                                 std::pair<std::int64_t, std::size_t>{e.id[i], 0});
      slot_of[i] = it->second;
    }
  }
  const std::size_t nw = e.walls.size();
  for (std::size_t i = 0; i < count; ++i) {
    const std::size_t k = slot_of[i];
    e.fx[i] = force.data[3 * k];
    e.fy[i] = force.data[3 * k + 1];
    e.fz[i] = force.data[3 * k + 2];
    e.tx[i] = torque.data[3 * k];
    e.ty[i] = torque.data[3 * k + 1];
    e.tz[i] = torque.data[3 * k + 2];
    for (std::size_t w = 0; w < nw; ++w) {
      e.wall_touch[i * nw + w] = wall_touch.data[k * nw + w];
      for (int c = 0; c < 3; ++c) {
        e.wall_shear[(i * nw + w) * 3 + c] = wall_shear.data[(k * nw + w) * 3 + c];
      }
    }
  }
  const auto pair_ids = file.Read<std::int64_t>(group + "/pair_ids");
  const auto pair_spring = file.Read<double>(group + "/pair_spring");
  std::vector<HistoryEntry> history(pair_spring.size() / 3);
  for (std::size_t k = 0; k < history.size(); ++k) {
    history[k].a = pair_ids.data[2 * k];
    history[k].b = pair_ids.data[2 * k + 1];
    for (int c = 0; c < 3; ++c) history[k].s[c] = pair_spring.data[3 * k + c];
  }
  e.Rebuild(&history);
  const auto sink_particles = file.Read<std::int64_t>(group + "/sink_particles");
  const auto sink_mass = file.Read<double>(group + "/sink_mass");
  for (std::size_t k = 0; k < e.sink_counts.size() && k < sink_particles.size(); ++k) {
    e.sink_counts[k].particles = sink_particles.data[k];
    e.sink_counts[k].mass = sink_mass.data[k];
  }
  e.forces_valid = file.GetIntAttribute(group, "forces_valid") != 0;
}

}  // namespace chutelab::dem
