// Linked cells, the Verlet list with its contact history, the active lists and the wall
// candidates.
#include <immintrin.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "chutelab/core/error.h"
#include "engine_impl.h"

namespace chutelab::dem {

using internal::Fmt;
using internal::HistoryEntry;
using internal::NearestImage;
using internal::SquaredDistance4;
using internal::WallContact;

namespace {

// Safety margin of the pair skip test (m): far above the rounding of the float gap (~1e-11 m)
// and of the positions.
constexpr double kGapMargin = 1e-9;

bool KeyLess(const HistoryEntry& h, std::pair<std::int64_t, std::int64_t> key) {
  return h.a < key.first || (h.a == key.first && h.b < key.second);
}

// The active list's test over the Verlet list (in pair order, not by rows: a row has three or
// four pairs): a pair stays when its gap is below the reach (cut = (r_i + reach) + r_j) or it is
// in contact, so that its history is cleared when it separates.
struct ListTest {
  const double *X, *Y, *Z, *R;
  const int *PI, *NB;
  const std::uint8_t* TOUCH;
  double len_z, half_z, reach;
  internal::ActivePair* out;
  int at;
};

template <bool kPeriodic>
[[gnu::always_inline]] inline void ListPair(ListTest& t, int p) {
  const int i = t.PI[p], j = t.NB[p];
  const double dx = t.X[i] - t.X[j], dy = t.Y[i] - t.Y[j];
  double dz = t.Z[i] - t.Z[j];
  if constexpr (kPeriodic) dz = NearestImage(dz, t.len_z, t.half_z);
  const double cut = (t.R[i] + t.reach) + t.R[j];
  t.out[t.at] = {p, i, j};
  t.at += (dx * dx + dy * dy + dz * dz < cut * cut) | (t.TOUCH[p] != 0);
}

// The same on four pairs at a time, the same operations per lane; returns the first pair not
// done.
template <bool kPeriodic>
__attribute__((target("avx2"))) int ListPairsAvx2(ListTest& t, int begin, int end) {
  const double* __restrict X = t.X;
  const double* __restrict Y = t.Y;
  const double* __restrict Z = t.Z;
  const double* __restrict R = t.R;
  const int* __restrict PI = t.PI;
  const int* __restrict NB = t.NB;
  const std::uint8_t* __restrict TOUCH = t.TOUCH;
  internal::ActivePair* __restrict out = t.out;
  int at = t.at;
  const __m256d reach = _mm256_set1_pd(t.reach);
  int p = begin;
  for (; p + 4 <= end; p += 4) {
    const int i0 = PI[p], i1 = PI[p + 1], i2 = PI[p + 2], i3 = PI[p + 3];
    const int j0 = NB[p], j1 = NB[p + 1], j2 = NB[p + 2], j3 = NB[p + 3];
#define CHUTELAB_LANES(V, k) _mm256_set_pd(V[k##3], V[k##2], V[k##1], V[k##0])
    const __m256d dx = _mm256_sub_pd(CHUTELAB_LANES(X, i), CHUTELAB_LANES(X, j));
    const __m256d dy = _mm256_sub_pd(CHUTELAB_LANES(Y, i), CHUTELAB_LANES(Y, j));
    __m256d dz = _mm256_sub_pd(CHUTELAB_LANES(Z, i), CHUTELAB_LANES(Z, j));
    const __m256d cut =
        _mm256_add_pd(_mm256_add_pd(CHUTELAB_LANES(R, i), reach), CHUTELAB_LANES(R, j));
#undef CHUTELAB_LANES
    __m256d r2;
    SquaredDistance4<kPeriodic>(dx, dy, dz, t.len_z, t.half_z, r2);
    const int keep = _mm256_movemask_pd(_mm256_cmp_pd(r2, _mm256_mul_pd(cut, cut), _CMP_LT_OQ)) |
                     (TOUCH[p] != 0) | (TOUCH[p + 1] != 0) << 1 | (TOUCH[p + 2] != 0) << 2 |
                     (TOUCH[p + 3] != 0) << 3;
    out[at] = {p, i0, j0};
    at += keep & 1;
    out[at] = {p + 1, i1, j1};
    at += (keep >> 1) & 1;
    out[at] = {p + 2, i2, j2};
    at += (keep >> 2) & 1;
    out[at] = {p + 3, i3, j3};
    at += (keep >> 3) & 1;
  }
  t.at = at;
  return p;
}

// Pairs [begin, end) into t.out; returns how many were kept.
template <bool kPeriodic>
int ListPairs(ListTest& t, int begin, int end) {
  static const bool avx2 = __builtin_cpu_supports("avx2");
  int p = avx2 ? ListPairsAvx2<kPeriodic>(t, begin, end) : begin;
  for (; p < end; ++p) ListPair<kPeriodic>(t, p);
  return t.at;
}

}  // namespace

void Engine::Impl::SetupCells(const Eigen::Vector3d& p_lo, const Eigen::Vector3d& p_hi,
                              double particles) {
  // The grid covers the particles' bounding box (the whole period along a periodic z), so a
  // large, mostly empty domain costs nothing; cells are at least one cutoff wide.
  const double cut = 2 * max_radius + opt.skin;
  grid_lo = opt.box_lo;
  Eigen::Vector3d hi = opt.box_hi;
  if (particles > 0) {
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
  const double cap = 8.0 * particles + 64;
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

void Engine::Impl::Permute(const std::vector<int>& order, int at, int size) {
  const int count = static_cast<int>(order.size());
  ForEachPerParticleArray([&](auto& v, std::size_t stride) {
    using T = typename std::decay_t<decltype(v)>::value_type;
    // The buffer is reused across rebuilds (no allocation once it has grown).
    const std::size_t bytes = v.size() * sizeof(T);
    if (scratch.size() * sizeof(double) < bytes) scratch.resize(bytes / sizeof(double) + 1);
    T* copy = reinterpret_cast<T*>(scratch.data());
    std::copy(v.begin(), v.end(), copy);
    v.resize(static_cast<std::size_t>(size) * stride);
    if (stride == 1) {
#pragma omp parallel for schedule(static) if (count > opt.parallel_min_particles)
      for (int k = 0; k < count; ++k) v[at + k] = copy[order[k]];
    } else {
#pragma omp parallel for schedule(static) if (count > opt.parallel_min_particles)
      for (int k = 0; k < count; ++k) {
        std::copy_n(copy + order[k] * stride, stride, v.begin() + (at + k) * stride);
      }
    }
  });
}

void Engine::Impl::SortByCell() {
  if (pending_gone > 0) RemoveGone();
  const int count = static_cast<int>(n());
  Eigen::Vector3d p_lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d p_hi = -p_lo;
  for (int i = 0; i < count; ++i) {
    p_lo = p_lo.cwiseMin(Eigen::Vector3d(x[i], y[i], z[i]));
    p_hi = p_hi.cwiseMax(Eigen::Vector3d(x[i], y[i], z[i]));
  }
  SetupCells(p_lo, p_hi, count);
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
  Permute(order, 0, count);
  cell_of.resize(count);
  for (int k = 0; k < count; ++k) cell_of[k] = cell[order[k]];
  own_end = count;
}

void Engine::Impl::Rebuild(const std::vector<HistoryEntry>* given_history) {
  const double start = omp_get_wtime();
  std::vector<HistoryEntry> history = given_history ? *given_history : CollectHistory();
  if (distributed()) {
    Redistribute(history);
    const int ncell = ncx * ncy * ncz;
    cell_start.assign(ncell + 1, 0);
    for (const int c : cell_of) ++cell_start[c + 1];
    for (int c = 0; c < ncell; ++c) cell_start[c + 1] += cell_start[c];
  } else {
    SortByCell();
  }
  const int count = static_cast<int>(n());
  const double len_z = opt.box_hi.z() - opt.box_lo.z();

  // Neighbour list (half list, j > i, within r_i + r_j + skin). With ranks the rows stop at the
  // last owned particle: a higher ghost's pairs are all of other ranks' particles.
  const int rows = own_end;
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
    for (int i = 0; i < rows; ++i) {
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
  for (int i = 0; i < rows; ++i) {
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
    for (int i = 0; i < rows; ++i) {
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
  if ((distributed() ? total : count) > 0) {
    Eigen::Vector3d v_lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
    Eigen::Vector3d v_hi = -v_lo;
    for (int i = 0; i < own_end; ++i) {
      v_lo = v_lo.cwiseMin(Eigen::Vector3d(vx[i], vy[i], vz[i]));
      v_hi = v_hi.cwiseMax(Eigen::Vector3d(vx[i], vy[i], vz[i]));
    }
    if (distributed()) {
      std::vector<double> bounds = {-v_lo.x(), -v_lo.y(), -v_lo.z(), v_hi.x(), v_hi.y(), v_hi.z()};
      ranks.Max(bounds);
      v_lo = -Eigen::Vector3d(bounds[0], bounds[1], bounds[2]);
      v_hi = Eigen::Vector3d(bounds[3], bounds[4], bounds[5]);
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

void Engine::Impl::FindWallCandidates() {
  // A particle moves less than half the skin between rebuilds and every wall's gap is a distance
  // (1-Lipschitz in the position), so one farther than radius + skin cannot touch before the
  // next rebuild. Particles in contact now stay candidates whatever the geometry says.
  wall_cand.clear();
  const std::size_t nw = walls.size();
  const int count = static_cast<int>(n());
  std::vector<std::uint8_t> near(count, 0);
#pragma omp parallel for schedule(static) if (count > opt.parallel_min_particles)
  for (int i = 0; i < own_end; ++i) {
    for (std::size_t w = 0; w < nw && !near[i]; ++w) {
      double normal[3], gap;
      near[i] = wall_touch[i * nw + w] ||
                WallContact(walls[w], x[i], y[i], z[i], rad[i] + opt.skin, normal, &gap);
    }
  }
  for (int i = 0; i < own_end; ++i) {
    if (near[i]) wall_cand.push_back(i);
  }
  wall_buf.resize(7 * wall_cand.size());
  moved_since_walls = 0;
}

void Engine::Impl::ListActive(int k) {
  const bool periodic = opt.periodic_z;
  const double len_z = opt.box_hi.z() - opt.box_lo.z(), half_z = 0.5 * len_z;
  const double reach = 2 * active_reach + kGapMargin;
  Part& part = parts[k];
  const int begin = nbr_start[part_begin[k]], end = nbr_start[part_begin[k + 1]];
  if (part.active.size() < static_cast<std::size_t>(end - begin)) part.active.resize(end - begin);
  ListTest t;
  t.X = x.data();
  t.Y = y.data();
  t.Z = z.data();
  t.R = rad.data();
  t.PI = pair_i.data();
  t.NB = nbr.data();
  t.TOUCH = touching.data();
  t.len_z = len_z;
  t.half_z = half_z;
  t.reach = reach;
  t.out = part.active.data();
  t.at = 0;
  part.active_count = periodic ? ListPairs<true>(t, begin, end) : ListPairs<false>(t, begin, end);
}

}  // namespace chutelab::dem
