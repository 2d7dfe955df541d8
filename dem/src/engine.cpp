#include "chutelab/dem/engine.h"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <string>

#include "chutelab/core/error.h"
#include "engine_impl.h"

namespace chutelab::dem {

using internal::Coef;
using internal::Fmt;
using internal::HistoryEntry;

namespace {

Coef MakeCoef(const ContactOptions& options, double k_n, const std::string& where) {
  // Coefficients for m* = 1 kg: eta scales as sqrt(m*), k_t does not depend on m*.
  const ContactCoefficients c = CoefficientsFromRestitution(options, k_n, 1.0, where);
  return Coef{c.k_n, c.k_t, c.eta_n, c.eta_t, c.mu, c.tangential, c.spring_cap};
}

}  // namespace

std::string internal::Fmt(double v) {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%.6g", v);
  return buffer;
}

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

void Engine::Impl::CheckTimeStep() {
  // The lightest particle sets the shortest contact.
  double m_min = std::numeric_limits<double>::infinity();
  for (double m : mass) m_min = std::min(m_min, m);
  m_min = ranks.Min(m_min);
  if (!std::isfinite(m_min)) return;  // no particle yet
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

Engine::Engine(const EngineOptions& options, std::vector<Wall> walls, std::vector<Sink> sinks,
               Ranks ranks)
    : impl_(std::make_unique<Impl>()) {
  std::string why;
  if (!options.IsValid(&why)) throw InputError(why);
  if (options.track_energy && ranks.size() > 1) {
    throw InputError("dem.track_energy: the energy tally runs on one rank, not " +
                     std::to_string(ranks.size()));
  }
  for (const Wall& wall : walls) {
    if (wall.kind == Wall::Kind::kPlane && std::abs(wall.normal.norm() - 1) > 1e-9) {
      throw InputError("dem wall '" + wall.name + "': the normal must be a unit vector");
    }
    if (wall.kind != Wall::Kind::kPlane && !(wall.radius > 0)) {
      throw InputError("dem wall '" + wall.name + "': radius must be positive");
    }
  }
  auto& d = *impl_;
  d.ranks = ranks;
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
  bool taken = false;
  for (int i = 0; i < d.own_end && !taken; ++i) {
    const double dx = d.x[i] - position.x(), dy = d.y[i] - position.y(), dz = d.z[i] - position.z();
    const double rs = d.rad[i] + radius + gap;
    taken = dx * dx + dy * dy + dz * dz < rs * rs;
  }
  return !d.ranks.Any(taken);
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
  // New particles come last in one process's order, so with ranks the last one takes them (the
  // rebuild moves them to their slabs); the history is of the pairs before.
  const std::vector<HistoryEntry> history = d.CollectHistory();
  const bool mine = d.ranks.rank() == d.ranks.size() - 1;
  if (d.distributed()) d.DropGhosts();
  const std::size_t nw = d.walls.size();
  for (const ParticleState& p : mine ? particles : std::vector<ParticleState>{}) {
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
  d.own_end = static_cast<int>(d.n());
  d.max_radius = r_max;
  d.CheckTimeStep();
  d.Rebuild(&history);
}

void Engine::Rebuild() { impl_->Rebuild(); }

std::size_t Engine::size() const { return impl_->n(); }
std::size_t Engine::total_size() const {
  return impl_->distributed() ? static_cast<std::size_t>(impl_->total) : impl_->n();
}
const Ranks& Engine::ranks() const { return impl_->ranks; }

double Engine::TotalMass() const {
  const auto& d = *impl_;
  if (!d.distributed()) {
    double sum = 0;
    for (double m : d.mass) sum += m;
    return sum;
  }
  const std::vector<double> all =
      d.ranks.Gather(std::vector<double>(d.mass.begin(), d.mass.begin() + d.own_end));
  std::vector<double> sum(1, 0.0);
  for (double m : all) sum[0] += m;
  d.ranks.Broadcast(sum);
  return sum[0];
}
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
  // This rank's particles and the pairs of their rows (each pair once over the ranks).
  const std::size_t end = d.own_end;
  for (std::size_t i = 0; i < end; ++i) {
    const double m = d.mass[i];
    e.kinetic += 0.5 * m * (d.vx[i] * d.vx[i] + d.vy[i] * d.vy[i] + d.vz[i] * d.vz[i]);
    e.rotational +=
        0.5 / d.inv_inertia[i] * (d.wx[i] * d.wx[i] + d.wy[i] * d.wy[i] + d.wz[i] * d.wz[i]);
    const Eigen::Vector3d r(d.x[i], d.y[i], d.z[i]);
    e.potential +=
        -m * d.opt.gravity.dot(r) - 0.5 * m * omega.cross(r - d.opt.axis_point).squaredNorm();
  }
  const double len_z = d.opt.box_hi.z() - d.opt.box_lo.z();
  for (std::size_t i = 0; i < end && !d.nbr_start.empty(); ++i) {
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
  for (std::size_t i = 0; i < end; ++i) {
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
  if (d.distributed()) {
    // Summed in rank order, the same on every rank (not the bits of one process's sums).
    const std::vector<double> parts =
        d.ranks.Gather({e.kinetic, e.rotational, e.potential, e.elastic}, /*everywhere=*/true);
    e.kinetic = e.rotational = e.potential = e.elastic = 0;
    for (std::size_t k = 0; k + 3 < parts.size(); k += 4) {
      e.kinetic += parts[k];
      e.rotational += parts[k + 1];
      e.potential += parts[k + 2];
      e.elastic += parts[k + 3];
    }
  }
  return e;
}

}  // namespace chutelab::dem
