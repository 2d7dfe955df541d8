// Checkpoints: the whole state, contact history included, so that a restart continues bit for
// bit.
#include <algorithm>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "chutelab/core/error.h"
#include "chutelab/core/hdf5.h"
#include "engine_impl.h"

namespace chutelab::dem {

using internal::BitsOf;
using internal::HistoryEntry;
using internal::IntOf;

void Engine::Save(H5File* file, const std::string& group) const {
  auto& d = *impl_;
  // Each rank's particles and pair history, gathered to rank 0 in the order of one process.
  const std::size_t nw = d.walls.size();
  const std::size_t record = 19 + 4 * nw;
  std::vector<double> mine;
  mine.reserve(record * static_cast<std::size_t>(d.own_end));
  for (int i = 0; i < d.own_end; ++i) {
    mine.insert(mine.end(),
                {d.x[i], d.y[i], d.z[i], d.vx[i], d.vy[i], d.vz[i], d.wx[i], d.wy[i], d.wz[i],
                 d.fx[i], d.fy[i], d.fz[i], d.tx[i], d.ty[i], d.tz[i], d.rad[i], d.density[i],
                 BitsOf(d.id[i]), static_cast<double>(d.tracer[i])});
    mine.insert(mine.end(), d.wall_shear.begin() + 3 * nw * i,
                d.wall_shear.begin() + 3 * nw * (i + 1));
    for (std::size_t w = 0; w < nw; ++w) mine.push_back(d.wall_touch[nw * i + w]);
  }
  const std::vector<double> all = d.ranks.Gather(mine);
  std::vector<double> pairs;
  for (const HistoryEntry& h : d.CollectHistory()) {
    pairs.insert(pairs.end(), {BitsOf(h.a), BitsOf(h.b), h.s[0], h.s[1], h.s[2]});
  }
  pairs = d.ranks.Gather(pairs);
  if (!d.ranks.root()) return;
  CHUTELAB_CHECK(file != nullptr, "rank 0 saves to a file");
  const std::uint64_t count = all.size() / record;
  auto column = [&](std::size_t from, std::size_t width) {
    std::vector<double> out(width * count);
    for (std::size_t i = 0; i < count; ++i) {
      std::copy_n(&all[i * record + from], width, &out[i * width]);
    }
    return out;
  };
  std::vector<std::int64_t> ids_out(count);
  std::vector<std::uint8_t> tracer(count);
  for (std::size_t i = 0; i < count; ++i) {
    ids_out[i] = IntOf(all[i * record + 17]);
    tracer[i] = all[i * record + 18] != 0;
  }
  file->Write(group + "/position", column(0, 3), {count, 3});
  file->Write(group + "/velocity", column(3, 3), {count, 3});
  file->Write(group + "/omega", column(6, 3), {count, 3});
  file->Write(group + "/force", column(9, 3), {count, 3});
  file->Write(group + "/torque", column(12, 3), {count, 3});
  file->Write(group + "/radius", column(15, 1), {count});
  file->Write(group + "/density", column(16, 1), {count});
  file->Write(group + "/id", ids_out, {count});
  file->Write(group + "/tracer", tracer, {count});
  file->Write(group + "/wall_shear", column(19, 3 * nw), {count, nw, 3});
  std::vector<std::uint8_t> touch(count * nw);
  for (std::size_t i = 0; i < count; ++i) {
    for (std::size_t w = 0; w < nw; ++w) touch[i * nw + w] = all[i * record + 19 + 3 * nw + w] != 0;
  }
  file->Write(group + "/wall_touch", touch, {count, nw});
  // Pairs between two ranks' particles were listed by both.
  std::vector<HistoryEntry> history(pairs.size() / 5);
  for (std::size_t k = 0; k < history.size(); ++k) {
    const double* r = &pairs[5 * k];
    history[k] = HistoryEntry{IntOf(r[0]), IntOf(r[1]), {r[2], r[3], r[4]}};
  }
  std::sort(history.begin(), history.end(), [](const HistoryEntry& l, const HistoryEntry& r) {
    return l.a < r.a || (l.a == r.a && l.b < r.b);
  });
  history.erase(std::unique(history.begin(), history.end(),
                            [](const HistoryEntry& l, const HistoryEntry& r) {
                              return l.a == r.a && l.b == r.b;
                            }),
                history.end());
  std::vector<std::int64_t> ids(2 * history.size());
  std::vector<double> springs(3 * history.size());
  for (std::size_t k = 0; k < history.size(); ++k) {
    ids[2 * k] = history[k].a;
    ids[2 * k + 1] = history[k].b;
    for (int c = 0; c < 3; ++c) springs[3 * k + c] = history[k].s[c];
  }
  file->Write(group + "/pair_ids", ids, {history.size(), 2});
  file->Write(group + "/pair_spring", springs, {history.size(), 3});
  std::vector<std::int64_t> sink_particles;
  std::vector<double> sink_mass;
  for (const auto& s : d.sink_counts) {
    sink_particles.push_back(s.particles);
    sink_mass.push_back(s.mass);
  }
  file->Write(group + "/sink_particles", sink_particles, {sink_particles.size()});
  file->Write(group + "/sink_mass", sink_mass, {sink_mass.size()});
  file->SetAttribute(group, "time", d.time);
  file->SetAttribute(group, "step", static_cast<std::int64_t>(d.step));
  file->SetAttribute(group, "escaped", static_cast<std::int64_t>(d.stats.escaped));
  file->SetAttribute(group, "dissipated", d.dissipated);
  file->SetAttribute(group, "forces_valid", static_cast<std::int64_t>(d.forces_valid));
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
  *this = Engine(opt, walls, sinks, d.ranks);
  auto& e = *impl_;
  e.time = file.GetDoubleAttribute(group, "time");
  e.step = file.GetIntAttribute(group, "step");
  e.stats.escaped = file.GetIntAttribute(group, "escaped");
  e.dissipated = file.GetDoubleAttribute(group, "dissipated");
  AddParticles(particles, /*check_overlap=*/false);
  // AddParticles rebuilt (re-sorted, and with ranks spread the particles); restore per-particle
  // history by id.
  const std::size_t local = e.n();
  std::vector<std::size_t> slot_of(local);
  {
    std::vector<std::pair<std::int64_t, std::size_t>> by_id(count);
    for (std::size_t k = 0; k < count; ++k) by_id[k] = {ids.data[k], k};
    std::sort(by_id.begin(), by_id.end());
    for (std::size_t i = 0; i < local; ++i) {
      auto it = std::lower_bound(by_id.begin(), by_id.end(),
                                 std::pair<std::int64_t, std::size_t>{e.id[i], 0});
      slot_of[i] = it->second;
    }
  }
  const std::size_t nw = e.walls.size();
  for (std::size_t i = 0; i < local; ++i) {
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
