// One force evaluation: the work parts, the per-part phases in parallel, the deterministic
// scatter of the contact forces into the particles' sums.
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "engine_impl.h"

namespace chutelab::dem {

void Engine::Impl::Partition() {
  // The owned particles are split (the ghosts after them are in no part).
  const int count = own_end;
  const int np =
      !opt.track_energy && count > opt.parallel_min_particles ? omp_get_max_threads() : 1;
  if (!split_again && static_cast<int>(part_begin.size()) == np + 1 && part_begin[np] == own_end) {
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
    part.active_count = 0;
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
  part_begin[np] = own_end;
  for (const int i : dirty) {
    const int k = static_cast<int>(std::upper_bound(part_begin.begin(), part_begin.end(), i) -
                                   part_begin.begin()) -
                  1;
    parts[k].dirty.push_back(i);
  }
  active_valid = false;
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
  const int first = part_begin[k], last = part_begin[k + 1];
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
  // Pairs with an earlier particle: of lower ranks (their rows come first), then of earlier
  // parts.
  for (const ContactForce& cf : face_forces) {
    if (cf.j >= first && cf.j < last) add_to_j(cf);
  }
  for (int q = 0; q < k; ++q) {
    for (const int index : parts[q].cross) {
      const ContactForce& cf = parts[q].contacts[index];
      if (cf.j >= first && cf.j < last) add_to_j(cf);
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
    if (cf.j < last) add_to_j(cf);
  }
}

void Engine::Impl::ComputeForces() {
  const int count = static_cast<int>(n());
  const bool track = opt.track_energy;
  SendGhosts();
  const double work_start = omp_get_wtime();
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
  const bool spread = distributed();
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
    if (spread) {  // the same on every thread: the barrier is met by all or none
#pragma omp master
      SendFaceForces();
#pragma omp barrier
    }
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
  rank_busy += now - work_start - face_wait;
  face_wait = 0;
  rank_particle_steps += own_end;
  std::int64_t active_pairs = 0;
  for (const Part& part : parts) active_pairs += part.active_count;
  stats.active_pairs = active_pairs;
  stats.contacts = contacts;
  stats.wall_contacts = wall_contacts;
  stats.max_overlap = max_overlap;
  forces_valid = true;
}

}  // namespace chutelab::dem
