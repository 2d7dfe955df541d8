// The engine over several ranks: the slabs, the particles' moves between them at rebuilds, the
// ghosts and their traffic before each force evaluation, and the gathering of the whole state.
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

#include "chutelab/core/error.h"
#include "engine_impl.h"

namespace chutelab::dem {

using internal::BitsOf;
using internal::HistoryEntry;
using internal::IntOf;

namespace {

constexpr std::size_t kHistoryRecord = 5;  // ids a, b and the spring

}  // namespace

std::size_t Engine::Impl::RecordSize() {
  std::size_t size = 0;
  ForEachPerParticleArray([&](auto&, std::size_t stride) { size += stride; });
  return size;
}

void Engine::Impl::AppendRecord(int i, std::vector<double>& out) {
  ForEachPerParticleArray([&](auto& v, std::size_t stride) {
    using T = typename std::decay_t<decltype(v)>::value_type;
    for (std::size_t k = 0; k < stride; ++k) {
      const T value = v[i * stride + k];
      if constexpr (std::is_same_v<T, std::int64_t>) {
        out.push_back(BitsOf(value));
      } else {
        out.push_back(static_cast<double>(value));
      }
    }
  });
}

void Engine::Impl::ReadRecords(const double* records, std::size_t count, std::size_t stride,
                               std::size_t at) {
  std::size_t offset = 0;
  ForEachPerParticleArray([&](auto& v, std::size_t width) {
    using T = typename std::decay_t<decltype(v)>::value_type;
    for (std::size_t i = 0; i < count; ++i) {
      const double* r = records + i * stride + offset;
      T* out = &v[(at + i) * width];
      for (std::size_t k = 0; k < width; ++k) {
        if constexpr (std::is_same_v<T, std::int64_t>) {
          out[k] = IntOf(r[k]);
        } else {
          out[k] = static_cast<T>(r[k]);
        }
      }
    }
    offset += width;
  });
}

void Engine::Impl::DropGhosts() {
  if (own_end == static_cast<int>(n())) return;
  ForEachPerParticleArray([&](auto& v, std::size_t stride) { v.resize(own_end * stride); });
  nbr_start.clear();
  need_rebuild = true;
}

void Engine::Impl::Redistribute(std::vector<HistoryEntry>& history) {
  DropGhosts();
  if (pending_gone > 0) RemoveGone();
  const int count = static_cast<int>(n());
  const int nranks = ranks.size(), me = ranks.rank();
  total = ranks.Sum(static_cast<std::int64_t>(count));
  const std::int64_t old_offset = ranks.ExclusiveSum(count);

  // The grid of one process: over the bounding box of all particles.
  std::vector<double> bounds(6, -std::numeric_limits<double>::infinity());
  for (int i = 0; i < count; ++i) {
    const double p[3] = {x[i], y[i], z[i]};
    for (int k = 0; k < 3; ++k) {
      bounds[k] = std::max(bounds[k], -p[k]);
      bounds[3 + k] = std::max(bounds[3 + k], p[k]);
    }
  }
  ranks.Max(bounds);
  SetupCells(Eigen::Vector3d(-bounds[0], -bounds[1], -bounds[2]),
             Eigen::Vector3d(bounds[3], bounds[4], bounds[5]), static_cast<double>(total));
  const double lo_z = opt.box_lo.z(), len_z = opt.box_hi.z() - opt.box_lo.z();
  if (opt.periodic_z) {
    for (int i = 0; i < count; ++i) {
      z[i] = lo_z + (z[i] - lo_z) - len_z * std::floor((z[i] - lo_z) / len_z);
      if (z[i] >= lo_z + len_z) z[i] -= len_z;
    }
  }
  const int layer_cells = ncx * ncy;
  std::vector<int> cell(count);
  for (int i = 0; i < count; ++i) {
    const int cx = std::clamp(static_cast<int>((x[i] - grid_lo.x()) / cell_x), 0, ncx - 1);
    const int cy = std::clamp(static_cast<int>((y[i] - grid_lo.y()) / cell_y), 0, ncy - 1);
    const int cz = std::clamp(static_cast<int>((z[i] - grid_lo.z()) / cell_z), 0, ncz - 1);
    cell[i] = (cz * ncy + cy) * ncx + cx;
  }

  // The slab faces: layers weighted by their particles' cost (the seconds per particle-step
  // each rank measured since the last rebuild, halfway to the mean so that the faces settle),
  // cut into equal shares. The integer weights sum exactly, so every rank finds the same faces.
  std::vector<double> cost(
      1, rank_particle_steps > 0 && rank_busy > 0 ? rank_busy / rank_particle_steps : -1.0);
  cost = ranks.Gather(cost, /*everywhere=*/true);
  double mean = 0;
  int measured = 0;
  for (double c : cost) {
    if (c > 0) mean += c, ++measured;
  }
  mean = measured > 0 ? mean / measured : 1.0;
  const double my_cost = cost[me] > 0 ? 0.5 * (cost[me] + mean) : mean;
  const std::int64_t weight = std::max<std::int64_t>(1, std::llround(1024.0 * my_cost / mean));
  std::vector<std::int64_t> layer_weight(ncz, 0);
  for (int i = 0; i < count; ++i) layer_weight[cell[i] / layer_cells] += weight;
  ranks.Sum(layer_weight);
  std::int64_t all_weight = 0;
  for (std::int64_t w : layer_weight) all_weight += w;
  // A face moves by one layer only when that layer's whole weight is to gain: otherwise it
  // would swing between two layers at every rebuild and move a layer's particles each time.
  const std::vector<int> old_faces = layer_begin;
  const bool same_grid =
      static_cast<int>(old_faces.size()) == nranks + 1 && old_faces[nranks] == ncz;
  layer_begin.assign(nranks + 1, ncz);
  layer_begin[0] = 0;
  {
    std::int64_t below = 0;
    int layer = 0;
    for (int q = 1; q < nranks; ++q) {
      const double target = static_cast<double>(all_weight) * q / nranks;
      while (layer < ncz && below + layer_weight[layer] / 2 < target) {
        below += layer_weight[layer++];
      }
      int face = layer;
      if (same_grid && std::abs(old_faces[q] - face) == 1) {
        // The weight below the old face against the target, and the same for the new one.
        std::int64_t below_old = below;
        for (int l = face; l < old_faces[q]; ++l) below_old += layer_weight[l];
        for (int l = old_faces[q]; l < face; ++l) below_old -= layer_weight[l];
        const double miss_old = std::abs(static_cast<double>(below_old) - target);
        const double miss_new = std::abs(static_cast<double>(below) - target);
        const std::int64_t one_layer = layer_weight[std::min(face, old_faces[q])];
        if (miss_old - miss_new < 0.5 * static_cast<double>(one_layer)) face = old_faces[q];
      }
      layer_begin[q] = std::max(face, layer_begin[q - 1]);
    }
  }
  auto owner_of_layer = [&](int layer) {
    return static_cast<int>(std::upper_bound(layer_begin.begin(), layer_begin.end(), layer) -
                            layer_begin.begin()) -
           1;
  };

  // The particles that change rank go to their new owner, with the history of their pairs (every
  // entry goes to the owners of its particles; a pair across a face goes to both). A record
  // leads with the particle's cell and its index in one process's order.
  const std::size_t size = RecordSize();
  const std::size_t record = 2 + size;
  std::vector<std::vector<double>> outgoing(nranks);
  std::vector<std::uint8_t> leaves(count, 0);
  std::vector<std::pair<std::int64_t, int>> owner_by_id(count);
  for (int i = 0; i < count; ++i) {
    const int q = owner_of_layer(cell[i] / layer_cells);
    owner_by_id[i] = {id[i], q};
    if (q == me) continue;
    leaves[i] = 1;
    ++stats.moved;
    std::vector<double>& out = outgoing[q];
    out.push_back(cell[i]);
    out.push_back(static_cast<double>(old_offset + i));
    AppendRecord(i, out);
  }
  std::sort(owner_by_id.begin(), owner_by_id.end());
  std::vector<std::vector<double>> history_out(nranks);
  for (const HistoryEntry& h : history) {
    int sent_to = -1;
    for (const std::int64_t member : {h.a, h.b}) {
      auto it = std::lower_bound(owner_by_id.begin(), owner_by_id.end(),
                                 std::pair<std::int64_t, int>{member, -1});
      if (it == owner_by_id.end() || it->first != member || it->second == sent_to) continue;
      sent_to = it->second;
      std::vector<double>& out = history_out[sent_to];
      out.insert(out.end(), {BitsOf(h.a), BitsOf(h.b), h.s[0], h.s[1], h.s[2]});
    }
  }
  for (int q = 0; q < nranks; ++q) {
    if (q != me) stats.sent_bytes += 8.0 * (outgoing[q].size() + history_out[q].size());
  }
  std::vector<int> from;
  const std::vector<double> arrived = ranks.Exchange(outgoing, &from);
  const std::vector<double> pairs_in = ranks.Exchange(history_out);
  history.resize(pairs_in.size() / kHistoryRecord);
  for (std::size_t k = 0; k < history.size(); ++k) {
    const double* r = &pairs_in[kHistoryRecord * k];
    history[k] = HistoryEntry{IntOf(r[0]), IntOf(r[1]), {r[2], r[3], r[4]}};
  }
  auto key_less = [](const HistoryEntry& l, const HistoryEntry& r) {
    return l.a < r.a || (l.a == r.a && l.b < r.b);
  };
  std::sort(history.begin(), history.end(), key_less);
  history.erase(std::unique(history.begin(), history.end(),
                            [](const HistoryEntry& l, const HistoryEntry& r) {
                              return l.a == r.a && l.b == r.b;
                            }),
                history.end());

  // The staying particles keep their places, the arrivals follow them. In one process's order
  // the arrivals from lower ranks come first, then the staying ones, then those from higher
  // ranks; a stable counting sort of that sequence by cell gives this rank's share of its order.
  int staying = 0;
  ForEachPerParticleArray([&](auto& v, std::size_t stride) {
    std::size_t k = 0;
    for (int i = 0; i < count; ++i) {
      if (leaves[i]) continue;
      if (k != static_cast<std::size_t>(i)) {
        std::copy_n(v.begin() + i * stride, stride, v.begin() + k * stride);
      }
      ++k;
    }
    staying = static_cast<int>(k);
  });
  {
    int k = 0;
    for (int i = 0; i < count; ++i) {
      if (!leaves[i]) cell[k++] = cell[i];
    }
  }
  const int arrivals = static_cast<int>(arrived.size() / record);
  const int owned = staying + arrivals;
  ForEachPerParticleArray([&](auto& v, std::size_t stride) { v.resize(owned * stride); });
  ReadRecords(arrived.data() + 2, arrivals, record, staying);
  cell.resize(owned);
  for (int k = 0; k < arrivals; ++k) cell[staying + k] = static_cast<int>(arrived[k * record]);
  int from_below = 0;
  for (int q = 0; q < me; ++q) from_below += from[q] / static_cast<int>(record);
  std::vector<int> sequence;
  sequence.reserve(owned);
  for (int k = 0; k < from_below; ++k) sequence.push_back(staying + k);
  for (int k = 0; k < staying; ++k) sequence.push_back(k);
  for (int k = from_below; k < arrivals; ++k) sequence.push_back(staying + k);
  const int ncell = ncx * ncy * ncz;
  cell_start.assign(ncell + 1, 0);
  for (const int c : cell) ++cell_start[c + 1];
  for (int c = 0; c < ncell; ++c) cell_start[c + 1] += cell_start[c];
  std::vector<int> order(owned);
  {
    std::vector<int> fill(cell_start.begin(), cell_start.end() - 1);
    for (const int i : sequence) order[fill[cell[i]]++] = i;
  }
  const std::int64_t offset = ranks.ExclusiveSum(owned);

  // The ghosts: rank q needs the particles of the layer below its slab and of the one above it
  // (wrapped when periodic) that come later in one process's order, those of higher ranks: a
  // pair with an earlier particle is in that particle's row, on its rank (see SendFaceForces).
  // Their records lead with the cell and the index in one process's order.
  std::vector<std::vector<int>> needed_by(ncz);
  for (int q = 0; q < nranks; ++q) {
    if (layer_begin[q] == layer_begin[q + 1] || q >= me) continue;
    for (int layer : {layer_begin[q] - 1, layer_begin[q + 1]}) {
      if (opt.periodic_z) layer = (layer + ncz) % ncz;
      if (layer < 0 || layer >= ncz || owner_of_layer(layer) != me) continue;
      if (std::find(needed_by[layer].begin(), needed_by[layer].end(), q) ==
          needed_by[layer].end()) {
        needed_by[layer].push_back(q);
      }
    }
  }
  std::vector<std::vector<double>> ghosts_out(nranks);
  std::vector<std::vector<int>> sent_index(nranks);
  for (int k = 0; k < owned; ++k) {
    const int i = order[k];
    for (const int q : needed_by[cell[i] / layer_cells]) {
      ghosts_out[q].push_back(cell[i]);
      ghosts_out[q].push_back(static_cast<double>(offset + k));
      AppendRecord(i, ghosts_out[q]);
      sent_index[q].push_back(k);
    }
  }
  for (const auto& out : ghosts_out) stats.sent_bytes += 8.0 * out.size();
  const std::vector<double> ghosts = ranks.Exchange(ghosts_out, &from);

  // The arrays: the owned particles in order, then the ghosts (in rank order, so in one
  // process's order).
  const int received = static_cast<int>(ghosts.size() / record);
  const int all = owned + received;
  Permute(order, 0, all);
  ReadRecords(ghosts.data() + 2, received, record, owned);
  cell_of.resize(all);
  for (int k = 0; k < owned; ++k) cell_of[k] = cell[order[k]];
  for (int k = 0; k < received; ++k) cell_of[owned + k] = static_cast<int>(ghosts[k * record]);
  own_end = owned;
  stats.ghosts = received;

  send_rank.clear();
  send_index.clear();
  receive_rank.clear();
  receive_at.clear();
  receive_count.clear();
  ghost_block.assign(received, 0);
  ghost_slot.assign(received, 0);
  int at = own_end;
  for (int q = 0; q < nranks; ++q) {
    if (!sent_index[q].empty()) {
      send_rank.push_back(q);
      send_index.push_back(sent_index[q]);
    }
    const int got = from[q] / static_cast<int>(record);
    if (got > 0) {
      for (int m = 0; m < got; ++m) {
        ghost_block[at - own_end + m] = static_cast<int>(receive_rank.size());
        ghost_slot[at - own_end + m] = m;
      }
      receive_rank.push_back(q);
      receive_at.push_back(at);
      receive_count.push_back(got);
      at += got;
    }
  }
  send_buffer.resize(send_rank.size());
  receive_buffer.resize(receive_rank.size());
  ghosts_current = false;
  face_out.resize(receive_rank.size());
  face_in.resize(send_rank.size());
  rank_busy = 0;
  rank_particle_steps = 0;
}

namespace {
constexpr int kGhostState = 9;  // x, y, z, vx, vy, vz, wx, wy, wz
}  // namespace

void Engine::Impl::PackGhosts() {
  std::vector<double>* fields[kGhostState] = {&x, &y, &z, &vx, &vy, &vz, &wx, &wy, &wz};
  for (std::size_t k = 0; k < send_rank.size(); ++k) {
    std::vector<double>& out = send_buffer[k];
    out.resize(kGhostState * send_index[k].size());
    double* o = out.data();
    for (const int i : send_index[k]) {
      for (const auto* f : fields) *o++ = (*f)[i];
    }
    stats.sent_bytes += 8.0 * out.size();
  }
  for (std::size_t k = 0; k < receive_rank.size(); ++k) {
    receive_buffer[k].resize(kGhostState * static_cast<std::size_t>(receive_count[k]));
  }
}

void Engine::Impl::UnpackGhosts() {
  std::vector<double>* fields[kGhostState] = {&x, &y, &z, &vx, &vy, &vz, &wx, &wy, &wz};
  for (std::size_t k = 0; k < receive_rank.size(); ++k) {
    const double* r = receive_buffer[k].data();
    for (int i = receive_at[k]; i < receive_at[k] + receive_count[k]; ++i) {
      for (auto* f : fields) (*f)[i] = *r++;
    }
  }
}

void Engine::Impl::SendGhosts() {
  if (!distributed()) return;
  if (ghosts_current) {
    ghosts_current = false;
    return;
  }
  PackGhosts();
  const double trade_start = omp_get_wtime();
  ranks.Trade(send_rank, send_buffer, receive_rank, receive_buffer);
  stats.seconds.exchange += omp_get_wtime() - trade_start;
  UnpackGhosts();
}

std::array<double, 4> Engine::Impl::TradeGhostsAndMaxima(const std::array<double, 4>& maxima) {
  // Every other rank gets the maxima, after the ghosts' state where it holds ghosts of this
  // rank's particles; with two ranks this is one message each way, where the ghosts and a
  // collective of the maxima took three waits.
  PackGhosts();
  const int nranks = ranks.size(), me = ranks.rank();
  std::vector<int> peers;
  for (int q = 0; q < nranks; ++q) {
    if (q != me) peers.push_back(q);
  }
  auto slot = [](const std::vector<int>& list, int q) {
    const auto it = std::find(list.begin(), list.end(), q);
    return it == list.end() ? -1 : static_cast<int>(it - list.begin());
  };
  std::vector<std::vector<double>> out(peers.size()), in(peers.size());
  for (std::size_t p = 0; p < peers.size(); ++p) {
    const int s = slot(send_rank, peers[p]), r = slot(receive_rank, peers[p]);
    if (s >= 0) out[p].swap(send_buffer[s]);
    out[p].insert(out[p].end(), maxima.begin(), maxima.end());
    if (r >= 0) in[p].swap(receive_buffer[r]);
    in[p].resize((r >= 0 ? kGhostState * static_cast<std::size_t>(receive_count[r]) : 0) + 4);
  }
  const double trade_start = omp_get_wtime();
  ranks.Trade(peers, out, peers, in);
  stats.seconds.exchange += omp_get_wtime() - trade_start;
  std::array<double, 4> all = maxima;
  for (std::size_t p = 0; p < peers.size(); ++p) {
    const double* m = in[p].data() + in[p].size() - 4;
    all[0] = std::max(all[0], m[0]);
    all[1] = std::max(all[1], m[1]);
    all[2] += m[2];
    all[3] = std::max(all[3], m[3]);
    const int s = slot(send_rank, peers[p]), r = slot(receive_rank, peers[p]);
    if (s >= 0) out[p].swap(send_buffer[s]);
    if (r >= 0) {
      in[p].resize(in[p].size() - 4);
      in[p].swap(receive_buffer[r]);
    }
  }
  UnpackGhosts();
  ghosts_current = true;
  return all;
}

void Engine::Impl::SendFaceForces() {
  face_forces.clear();
  if (!distributed()) return;
  // This rank's contacts with ghosts, in pair order (the parts in order, each part's cross
  // list in order), back to the ghosts' owners: their slot in what the owner sent, f and c.
  for (auto& out : face_out) out.clear();
  for (const Part& part : parts) {
    for (const int index : part.cross) {
      const ContactForce& cf = part.contacts[index];
      if (cf.j < own_end) continue;
      const int g = cf.j - own_end;
      face_out[ghost_block[g]].insert(face_out[ghost_block[g]].end(),
                                      {static_cast<double>(ghost_slot[g]), cf.f[0], cf.f[1],
                                       cf.f[2], cf.c[0], cf.c[1], cf.c[2]});
    }
  }
  for (const auto& out : face_out) stats.sent_bytes += 8.0 * out.size();
  const double wait_start = omp_get_wtime();  // waiting, not work (the load balance's cost)
  ranks.TradeAnySize(receive_rank, face_out, send_rank, face_in);
  face_wait += omp_get_wtime() - wait_start;
  stats.seconds.exchange += omp_get_wtime() - wait_start;
  // From the lower ranks in rank order, each in its pair order: the order of one process.
  for (std::size_t k = 0; k < send_rank.size(); ++k) {
    const std::vector<double>& in = face_in[k];
    for (std::size_t r = 0; r + 6 < in.size(); r += 7) {
      ContactForce cf;
      cf.i = -1;
      cf.j = send_index[k][static_cast<std::size_t>(in[r])];
      for (int c = 0; c < 3; ++c) {
        cf.f[c] = in[r + 1 + c];
        cf.c[c] = in[r + 4 + c];
      }
      cf.diss = 0;
      face_forces.push_back(cf);
    }
  }
}

ParticleArrays Engine::Gather(bool everywhere) const {
  const auto& d = *impl_;
  constexpr int kFields = 12;
  std::vector<double> mine;
  mine.reserve(kFields * static_cast<std::size_t>(d.own_end));
  for (int i = 0; i < d.own_end; ++i) {
    mine.insert(mine.end(), {d.x[i], d.y[i], d.z[i], d.vx[i], d.vy[i], d.vz[i], d.wx[i], d.wy[i],
                             d.wz[i], d.rad[i], d.mass[i], BitsOf(d.id[i])});
  }
  const std::vector<double> all = d.ranks.Gather(mine, everywhere);
  ParticleArrays out;
  const std::size_t count = all.size() / kFields;
  std::vector<double>* fields[kFields - 1] = {&out.x,  &out.y,      &out.z,   &out.vx,
                                              &out.vy, &out.vz,     &out.wx,  &out.wy,
                                              &out.wz, &out.radius, &out.mass};
  for (auto* f : fields) f->resize(count);
  out.id.resize(count);
  for (std::size_t i = 0; i < count; ++i) {
    const double* r = &all[kFields * i];
    for (int k = 0; k < kFields - 1; ++k) (*fields[k])[i] = r[k];
    out.id[i] = IntOf(r[kFields - 1]);
  }
  return out;
}

}  // namespace chutelab::dem
