#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <numbers>
#include <sstream>

#include <fmt/format.h>

#include "chutelab/core/error.h"
#include "chutelab/core/limits.h"
#include "chutelab/dem/scene.h"

namespace chutelab::dem {

namespace {
// 10^6 s of simulated time (11.6 days): far beyond any run, far below a step-count overflow.
constexpr double kMaxSimulatedTime = 1e6;

std::string Num(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}
bool Fail(std::string* why, const std::string& message) {
  if (why) *why = message;
  return false;
}
// Ranges that follow from the scene rather than from one key (issue 31, item 12b): a spring
// that the particle's own weight squashes by a tenth of its diameter holds no bed (k_n =
// 1e-3 N/m runs, and its product looks normal), and a feed slab of over 10^7 spheres
// (diameter 1e-9 m) is not a chute but an allocation failure.
void CheckScale(const SceneOptions& s, const ConfigNode& dem) {
  const double d = s.particle_diameter;
  const double weight = s.particle_density * std::numbers::pi / 6 * d * d * d * 9.81;
  for (const auto& [key, k_n] : {std::pair{"contact.particle_particle.k_n", s.engine.k_n_particle},
                                 {"contact.particle_wall.k_n", s.engine.k_n_wall}}) {
    if (weight / k_n > 0.1 * d) {
      dem.Fail(key, fmt::format("= {:.6g} N/m is too soft: a particle's own weight ({:.3g} N) "
                                "squashes it by {:.3g} m, over a tenth of its diameter",
                                k_n, weight, weight / k_n));
    }
  }
  const double a = 2 * d * (1 + s.feed.lattice_gap) / std::sqrt(3.0);
  const double slab =
      2 * ((s.feed.x_max - s.feed.x_min) / a + 1) * ((s.feed.y_max - s.feed.y_min) / a + 1);
  if (s.feed.mass_rate > 0 && !(slab <= 1e7)) {
    dem.Fail("particles.diameter",
             fmt::format("= {:.6g} m: a feed slab across the inlet would hold {:.3g} spheres "
                         "(at most 1e7)",
                         d, slab));
  }
}

}  // namespace

bool ChuteOptions::IsValid(std::string* why) const {
  if (!(radius > 0)) return Fail(why, "dem.chute.radius = " + Num(radius) + ": must be positive");
  if (!(inclination_deg >= 0 && inclination_deg < 90)) {
    return Fail(why,
                "dem.chute.inclination_deg = " + Num(inclination_deg) + ": must be in [0, 90)");
  }
  if (!(z_outlet > z_start)) return Fail(why, "dem.chute.z_outlet must exceed dem.chute.z_start");
  if (!std::isfinite(rpm) || std::abs(rpm) > 1000) {
    return Fail(why, "dem.rpm = " + Num(rpm) + ": must be within +-1000");
  }
  return true;
}

bool FeedOptions::IsValid(std::string* why) const {
  if (!(mass_rate >= 0))
    return Fail(why, "dem.feed.mass_rate = " + Num(mass_rate) + ": must be >= 0");
  if (!(x_max > x_min) || !(y_max > y_min)) {
    return Fail(why, "dem.feed: the insertion rectangle is empty (x_min < x_max, y_min < y_max)");
  }
  if (!(lattice_gap >= 0)) {
    return Fail(why, "dem.feed.lattice_gap = " + Num(lattice_gap) +
                         ": a negative gap asks for overlapping insertion");
  }
  if (!(tracer_fraction >= 0 && tracer_fraction <= 1)) {
    return Fail(why, "dem.feed.tracer_fraction = " + Num(tracer_fraction) + ": must be in [0, 1]");
  }
  if (!velocity.allFinite()) return Fail(why, "dem.feed.velocity must be finite");
  if (seed < 0) return Fail(why, "dem.feed.seed = " + std::to_string(seed) + ": must be >= 0");
  return true;
}

bool FeedOptions::IsTracer(std::int64_t id) const {
  if (!(tracer_fraction > 0)) return false;
  return id % std::max<std::int64_t>(1, std::llround(1 / tracer_fraction)) == 0;
}

double FeedOptions::Jitter(std::int64_t id, double diameter) const {
  if (seed == 0) return 0;
  // splitmix64 of (seed, id): uniform in [-1, 1).
  std::uint64_t h =
      static_cast<std::uint64_t>(seed) * 0x9E3779B97F4A7C15ull + static_cast<std::uint64_t>(id);
  h = (h ^ (h >> 30)) * 0xBF58476D1CE4E5B9ull;
  h = (h ^ (h >> 27)) * 0x94D049BB133111EBull;
  h ^= h >> 31;
  const double u = static_cast<double>(h >> 11) * 0x1.0p-52 - 1;
  // Two neighbours' z move apart or together by at most 0.9 gap d: they stay clear.
  return 0.45 * lattice_gap * diameter * u;
}

void FeedOptions::Read(const ConfigNode& node) {
  node.Get("mass_rate", &mass_rate);
  node.Get("x_min", &x_min);
  node.Get("x_max", &x_max);
  node.Get("y_min", &y_min);
  node.Get("y_max", &y_max);
  node.Get("z", &z);
  node.Get("velocity", &velocity);
  node.Get("lattice_gap", &lattice_gap);
  node.Get("tracer_fraction", &tracer_fraction);
  node.Get("seed", &seed);
  node.GetEnum("blocked", &blocked, kBlockedFeedNames);
}

bool RunOptions::IsValid(std::string* why) const {
  if (!(end_time > 0))
    return Fail(why, "dem.run.end_time = " + Num(end_time) + ": must be positive");
  if (!(sample_interval > 0)) return Fail(why, "dem.run.sample_interval must be positive");
  if (!(tracer_interval >= 0)) return Fail(why, "dem.run.tracer_interval must be >= 0");
  if (!(average_time >= 0)) return Fail(why, "dem.run.average_time must be >= 0");
  if (!(steady_window > 0) || !(steady_tolerance > 0)) {
    return Fail(why, "dem.run.steady_window and steady_tolerance must be positive");
  }
  if (!(view.interval >= 0) || !(view.duration > 0)) {
    return Fail(why, "dem.run.view: interval must be >= 0 and duration > 0");
  }
  if (view.interval > 0 && !(view.box_max.array() > view.box_min.array()).all()) {
    return Fail(why, "dem.run.view: box_max must exceed box_min on every axis");
  }
  if (snapshot_interval < 0 || checkpoint_interval < 0 || !(progress_interval > 0)) {
    return Fail(why, "dem.run: intervals must be >= 0 (progress_interval > 0)");
  }
  // Step counts are 64-bit: 1e30 s overflowed them (one step, then "stopped: end time").
  for (const auto& [key, value] : {std::pair<const char*, double>{"end_time", end_time},
                                   {"sample_interval", sample_interval},
                                   {"tracer_interval", tracer_interval},
                                   {"average_time", average_time},
                                   {"steady_window", steady_window},
                                   {"snapshot_interval", snapshot_interval},
                                   {"view.interval", view.interval},
                                   {"view.duration", view.duration},
                                   {"checkpoint_interval", checkpoint_interval},
                                   {"progress_interval", progress_interval}}) {
    if (const std::string problem = RangeProblem(value, 0, kMaxSimulatedTime); !problem.empty()) {
      return Fail(why, std::string("dem.run.") + key + " " + problem + " (s)");
    }
  }
  return true;
}

bool FieldOptions::IsValid(std::string* why) const {
  if (nx < 1 || ny < 1 || nz < 1) return Fail(why, "dem.fields: nx, ny, nz must be >= 1");
  // Checked before allocation: each cell holds a few accumulated doubles.
  const double cells = static_cast<double>(nx) * ny * nz;
  if (const std::string problem = SizeProblem(cells, 8 * sizeof(double)); !problem.empty()) {
    return Fail(why, fmt::format("dem.fields: {} x {} x {} cells: {}", nx, ny, nz, problem));
  }
  return true;
}

SceneOptions SceneOptions::FromConfig(const ConfigNode& dem) {
  SceneOptions s;
  EngineOptions& e = s.engine;
  e.particle_wall.friction = 0.22;
  dem.GetEnum("integrator", &e.integrator, kIntegratorNames);
  dem.Get("dt", &e.dt);
  dem.Get("skin", &e.skin);
  dem.GetEnum("dt_check", &e.dt_check, kDtCheckNames);
  dem.Get("min_steps_per_contact", &e.min_steps_per_contact);
  dem.Get("rpm", &s.chute.rpm);
  const ConfigNode chute = dem.Child("chute");
  chute.Get("radius", &s.chute.radius);
  chute.Get("inclination_deg", &s.chute.inclination_deg);
  chute.Get("z_start", &s.chute.z_start);
  chute.Get("z_outlet", &s.chute.z_outlet);
  chute.Get("z_axis", &s.chute.z_axis);
  const ConfigNode particles = dem.Child("particles");
  particles.Get("diameter", &s.particle_diameter);
  particles.Get("density", &s.particle_density);
  const ConfigNode contact = dem.Child("contact");
  const ConfigNode pp = contact.Child("particle_particle");
  e.particle_particle.Read(pp);
  pp.Get("k_n", &e.k_n_particle);
  const ConfigNode pw = contact.Child("particle_wall");
  e.particle_wall.Read(pw);
  pw.Get("k_n", &e.k_n_wall);
  const ConfigNode stiffness = dem.Child("stiffness");
  stiffness.Get("max_overlap", &s.max_overlap);
  stiffness.Get("impact_speed", &s.impact_speed);
  stiffness.Get("steps_per_contact", &s.steps_per_contact);
  s.feed.Read(dem.Child("feed"));
  const ConfigNode run = dem.Child("run");
  run.Get("end_time", &s.run.end_time);
  run.Get("stop_when_steady", &s.run.stop_when_steady);
  run.Get("steady_window", &s.run.steady_window);
  run.Get("steady_tolerance", &s.run.steady_tolerance);
  run.Get("average_time", &s.run.average_time);
  run.Get("sample_interval", &s.run.sample_interval);
  run.Get("tracer_interval", &s.run.tracer_interval);
  run.Get("snapshot_interval", &s.run.snapshot_interval);
  const ConfigNode view = run.Child("view");
  view.Get("interval", &s.run.view.interval);
  view.Get("duration", &s.run.view.duration);
  view.Get("box_min", &s.run.view.box_min);
  view.Get("box_max", &s.run.view.box_max);
  run.Get("checkpoint_interval", &s.run.checkpoint_interval);
  run.Get("progress_interval", &s.run.progress_interval);
  const ConfigNode fields = dem.Child("fields");
  fields.Get("nx", &s.fields.nx);
  fields.Get("ny", &s.fields.ny);
  fields.Get("nz", &s.fields.nz);
  std::string why;
  if (!s.IsValid(&why)) throw InputError(dem.SourceFor(why) + ": " + why);
  s.Derive();
  if (!s.engine.IsValid(&why)) throw InputError(dem.SourceFor(why) + ": " + why);
  CheckScale(s, dem);
  return s;
}

bool SceneOptions::IsValid(std::string* why) const {
  if (!(particle_diameter > 0)) {
    return Fail(why, "dem.particles.diameter = " + Num(particle_diameter) + ": must be positive");
  }
  if (!(particle_density > 0)) {
    return Fail(why, "dem.particles.density = " + Num(particle_density) + ": must be positive");
  }
  if (max_overlap < 0 || !(impact_speed > 0) || steps_per_contact < 0) {
    return Fail(why, "dem.stiffness: max_overlap, steps_per_contact >= 0, impact_speed > 0");
  }
  return chute.IsValid(why) && feed.IsValid(why) && run.IsValid(why) && fields.IsValid(why) &&
         engine.IsValid(why);
}

void SceneOptions::Derive() {
  const double th = chute.inclination_deg * std::numbers::pi / 180;
  const Eigen::Vector3d up(0, std::cos(th), -std::sin(th));  // lab vertical in the chute frame
  engine.gravity = -9.81 * up;
  engine.frame_omega = chute.rpm * 2 * std::numbers::pi / 60 * up;
  engine.axis_point = {0, 0, chute.z_axis};
  const double d = particle_diameter;
  engine.box_lo = {-chute.radius - 4 * d, -4 * d, chute.z_start - 4 * d};
  engine.box_hi = {chute.radius + 4 * d, std::max(chute.radius, feed.y_max) + 0.05,
                   chute.z_outlet + 4 * d};
  const double m = particle_density * std::numbers::pi / 6 * d * d * d;
  if (max_overlap > 0) {
    engine.k_n_particle = StiffnessForMaxOverlap(m / 2, impact_speed, max_overlap * d);
    engine.k_n_wall = StiffnessForMaxOverlap(m, impact_speed, max_overlap * d);
  }
  if (steps_per_contact > 0) {
    const auto pp =
        CoefficientsFromRestitution(engine.particle_particle, engine.k_n_particle, m / 2);
    const auto pw = CoefficientsFromRestitution(engine.particle_wall, engine.k_n_wall, m);
    engine.dt = std::min(ContactTime(pp.k_n, pp.eta_n, m / 2), ContactTime(pw.k_n, pw.eta_n, m)) /
                steps_per_contact;
  }
}

std::vector<Eigen::Vector3d> FeedSlab(const SceneOptions& s, double* slab_depth) {
  const double d = s.particle_diameter, r = d / 2;
  const double a = 2 * d * (1 + s.feed.lattice_gap) / std::sqrt(3.0);  // cube edge
  *slab_depth = a;
  const double R = s.chute.radius;
  std::vector<Eigen::Vector3d> out;
  for (int layer = 0; layer < 2; ++layer) {
    const double off = layer * a / 2;
    for (double x = s.feed.x_min + r + off; x <= s.feed.x_max - r + 1e-12; x += a) {
      for (double y = s.feed.y_min + r + off; y <= s.feed.y_max - r + 1e-12; y += a) {
        const double rho = std::hypot(x, y - R);
        if (y <= R && rho > R - r * 1.01) continue;  // outside the semi-cylinder
        if (std::abs(x) > R - r * 1.01) continue;
        out.emplace_back(x, y, s.feed.z + r + off);
      }
    }
  }
  return out;
}

std::vector<ParticleState> ReadLammpsData(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path + ": cannot open LAMMPS data file");
  std::vector<ParticleState> particles;
  std::string line;
  std::size_t expected = 0;
  enum { kHeader, kAtoms, kVelocities, kOther } section = kHeader;
  std::vector<std::size_t> slot_of_id;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    const auto hash = line.find('#');
    if (hash != std::string::npos) line.resize(hash);
    std::istringstream words(line);
    std::string first;
    if (!(words >> first)) continue;
    if (first == "Atoms") {
      section = kAtoms;
      continue;
    }
    if (first == "Velocities") {
      section = kVelocities;
      continue;
    }
    if (std::isalpha(static_cast<unsigned char>(first[0]))) {
      section = kOther;
      continue;
    }
    if (section == kHeader) {
      std::string what;
      words >> what;
      if (what == "atoms") expected = std::stoul(first);
      continue;
    }
    const auto where = path + ":" + std::to_string(line_no);
    if (section == kAtoms) {
      std::istringstream row(line);
      long long id = 0;
      int type = 0;
      double diameter = 0, density = 0, x = 0, y = 0, z = 0;
      if (!(row >> id >> type >> diameter >> density >> x >> y >> z)) {
        throw InputError(where + ": expected 'id type diameter density x y z' (atom_style sphere)");
      }
      ParticleState p;
      p.id = id;
      p.radius = diameter / 2;
      p.density = density;
      p.position = {x, y, z};
      if (static_cast<std::size_t>(id) >= slot_of_id.size()) slot_of_id.resize(id + 1, SIZE_MAX);
      slot_of_id[id] = particles.size();
      particles.push_back(p);
    } else if (section == kVelocities) {
      std::istringstream row(line);
      long long id = 0;
      double v[6];
      if (!(row >> id >> v[0] >> v[1] >> v[2] >> v[3] >> v[4] >> v[5])) {
        throw InputError(where + ": expected 'id vx vy vz wx wy wz'");
      }
      if (id < 0 || static_cast<std::size_t>(id) >= slot_of_id.size() ||
          slot_of_id[id] == SIZE_MAX) {
        throw InputError(where + ": velocity for unknown atom id " + std::to_string(id));
      }
      auto& p = particles[slot_of_id[id]];
      p.velocity = {v[0], v[1], v[2]};
      p.omega = {v[3], v[4], v[5]};
    }
  }
  if (particles.empty() || (expected && particles.size() != expected)) {
    throw InputError(path + ": expected " + std::to_string(expected) + " atoms, read " +
                     std::to_string(particles.size()));
  }
  return particles;
}

ParticleState ChuteFromLammps(const ParticleState& lammps, double radius) {
  ParticleState p = lammps;
  auto turn = [](const Eigen::Vector3d& v) { return Eigen::Vector3d(-v.y(), v.x(), v.z()); };
  p.position = turn(lammps.position) + Eigen::Vector3d(0, radius, 0);
  p.velocity = turn(lammps.velocity);
  p.omega = turn(lammps.omega);  // a proper rotation turns the spin the same way
  return p;
}

}  // namespace chutelab::dem
