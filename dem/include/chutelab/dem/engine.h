// The DEM engine: soft spheres in the co-rotating chute frame, analytic walls, linked cells
// with a Verlet list, structure-of-arrays state and contact history in flat arrays.
//
//   Engine engine(options, walls, sinks);
//   engine.AddParticles(particles);
//   engine.Step(1000);
//
// Equations of motion in the frame rotating at Omega about the axis through r_axis
// (Shirsath et al. 2015, eq. 3-4):
//   m dv/dt = F_contact + m g - 2 m Omega x v - m Omega x (Omega x (r - r_axis))
//   I dw/dt = T_contact - I Omega x w
// The Coriolis terms are integrated by an implicit midpoint (Cayley) update, so a free
// particle's speed and a free sphere's spin magnitude are kept exactly.
//
// Results do not depend on the thread count: every pair force is computed once, and each
// particle sums its contacts in pair order (docs/physics.md, "Parallel parts and determinism").
//
// Over several MPI ranks (Ranks::World() under mpirun) each rank owns the particles of a slab
// along z and holds copies (ghosts) of the higher ranks' particles in the cell layer on either
// side; the result does not depend on the number of ranks either (docs/physics.md, "Ranks").
// Every member that says "collective" must then be called by every rank, in the same order.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "chutelab/core/config.h"
#include "chutelab/dem/contact.h"
#include "chutelab/dem/ranks.h"

namespace chutelab {
class H5File;
}

namespace chutelab::dem {

enum class Integrator { kSymplecticEuler, kVelocityVerlet };
inline constexpr EnumNames<Integrator, 2> kIntegratorNames{
    {{"symplectic_euler", Integrator::kSymplecticEuler},
     {"velocity_verlet", Integrator::kVelocityVerlet}}};

// What to do when dt is coarse for the contact time (t_c / dt below min_steps_per_contact).
enum class DtCheck { kRefuse, kWarn };
inline constexpr EnumNames<DtCheck, 2> kDtCheckNames{
    {{"refuse", DtCheck::kRefuse}, {"warn", DtCheck::kWarn}}};

struct ParticleState {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  Eigen::Vector3d velocity = Eigen::Vector3d::Zero();
  Eigen::Vector3d omega = Eigen::Vector3d::Zero();  // rad/s
  double radius = 1.5e-3;
  double density = 2550;
  std::int64_t id = 0;
  bool tracer = false;
};

// An analytic wall using the particle-wall contact law.
struct Wall {
  enum class Kind {
    kPlane,         // point on the plane, unit normal into the domain
    kCylinder,      // full cylinder, axis parallel to z through `point`; particles inside
    kSemiCylinder,  // its lower half (y <= point.y) plus the two rim edges at y = point.y
  };
  Kind kind = Kind::kPlane;
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal = Eigen::Vector3d::UnitY();
  double radius = 0;
  std::string name;
};

// A removal half-space: particles with (r - point) . normal > 0 are removed and counted.
struct Sink {
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();
  std::string name;
};

struct EngineOptions {
  Integrator integrator = Integrator::kSymplecticEuler;
  double dt = 2.5e-6;  // s
  Eigen::Vector3d gravity = Eigen::Vector3d(0, -9.81, 0);
  Eigen::Vector3d frame_omega = Eigen::Vector3d::Zero();  // Omega, rad/s
  Eigen::Vector3d axis_point = Eigen::Vector3d::Zero();   // r_axis
  double skin = 3e-4;                                     // Verlet skin, m
  // The domain: particles that leave it (other than through a sink) are removed as escaped.
  Eigen::Vector3d box_lo = Eigen::Vector3d::Constant(-1);
  Eigen::Vector3d box_hi = Eigen::Vector3d::Constant(1);
  bool periodic_z = false;  // z wraps over [box_lo.z, box_hi.z)
  ContactOptions particle_particle;
  ContactOptions particle_wall{.friction = 0.22};
  double k_n_particle = 7e4;  // N/m
  double k_n_wall = 7e4;      // N/m
  double min_steps_per_contact = 20;
  DtCheck dt_check = DtCheck::kRefuse;
  // Accumulate dissipated energy (costs a little); needed by EnergyReport().dissipated.
  bool track_energy = false;
  // Below this many particles the loops run on one thread (thread start-up would cost more).
  int parallel_min_particles = 2000;

  bool IsValid(std::string* why) const;
};

struct EnergyReport {
  double kinetic = 0;     // translational, relative to the rotating frame
  double rotational = 0;  // 1/2 I w^2
  double potential = 0;   // gravity and centrifugal potential
  double elastic = 0;     // normal and tangential springs
  double dissipated = 0;  // since the start (track_energy)
  double Total() const { return kinetic + rotational + potential + elastic + dissipated; }
};

struct SinkCount {
  std::string name;
  std::int64_t particles = 0;
  double mass = 0;  // kg
};

struct EngineStats {
  std::int64_t steps = 0;
  std::int64_t rebuilds = 0;
  std::int64_t pairs = 0;          // in the current Verlet list
  std::int64_t active_pairs = 0;   // in the current active list (the pairs that may touch soon)
  std::int64_t active_lists = 0;   // active lists made since the start
  std::int64_t contacts = 0;       // particle-particle, last step
  std::int64_t wall_contacts = 0;  // last step
  std::int64_t escaped = 0;        // left the domain other than through a sink
  double max_overlap = 0;          // m, last step, over particle and wall contacts
  double max_speed = 0;            // m/s, last step, over all particles (and ranks)
  std::int64_t ghosts = 0;         // with ranks: other ranks' particles this rank holds
  double sent_bytes = 0;           // with ranks: sent to other ranks since the start
  std::int64_t moved = 0;          // with ranks: particles this rank sent to another since then
  double contact_time_particle = 0;
  double contact_time_wall = 0;
  std::vector<std::string> warnings;
  // Wall-clock seconds spent in each phase since the start (for benchmarks and progress).
  struct PhaseSeconds {
    double pairs = 0;      // particle-particle forces, with the active-list passes
    double walls = 0;      // particle-wall forces
    double scatter = 0;    // forces summed onto the particles (with the wait for the slowest part)
    double integrate = 0;  // kicks, drift and the removal checks
    double rebuild = 0;    // re-sorting and the Verlet list
    double exchange = 0;   // with ranks: the per-step trades (ghosts; face forces and maxima,
                           // which scatter and integrate include as well)
  } seconds;
};

// Every particle's state, in the order of one process (Engine::Gather).
struct ParticleArrays {
  std::vector<double> x, y, z, vx, vy, vz, wx, wy, wz, radius, mass;
  std::vector<std::int64_t> id;
  std::size_t size() const { return x.size(); }
};

class Engine {
 public:
  // Validates the options and walls; throws InputError naming the field. The particles are
  // spread over `ranks` (every rank constructs the engine with the same arguments).
  Engine(const EngineOptions& options, std::vector<Wall> walls, std::vector<Sink> sinks = {},
         Ranks ranks = Ranks::World());
  ~Engine();
  Engine(Engine&&) noexcept;
  Engine& operator=(Engine&&) noexcept;

  // Adds particles at rest in history (collective: every rank passes the same particles). Throws
  // InputError naming the ids if one overlaps another particle (when check_overlap), has a
  // non-positive radius or density, or lies outside the box.
  void AddParticles(const std::vector<ParticleState>& particles, bool check_overlap = true);
  // True if a sphere of `radius` at `position` would overlap no particle (gap >= `gap`);
  // collective.
  bool IsFree(const Eigen::Vector3d& position, double radius, double gap = 0) const;

  // Advances `steps` steps (collective). Throws InputError naming the particle id and step if a
  // position, velocity or spin becomes non-finite.
  void Step(std::int64_t steps = 1);

  // Re-sorts the particles by cell and rebuilds the neighbour list now (done automatically when
  // needed; a checkpoint calls it so that a restart continues bit for bit); collective.
  void Rebuild();

  // This rank's particles (with ranks, its ghosts too: use Gather for the whole state).
  std::size_t size() const;
  // The particles over all ranks.
  std::size_t total_size() const;
  // Every particle, in the order of one process, on rank 0 (`everywhere`: on every rank);
  // collective.
  ParticleArrays Gather(bool everywhere = false) const;
  // The mass of all particles, summed in the order of one process, on every rank; collective.
  double TotalMass() const;
  const Ranks& ranks() const;
  double time() const;
  std::int64_t step() const;
  ParticleState Particle(std::size_t index) const;
  std::vector<ParticleState> Particles() const;
  // Replaces particle `index` (same id slot); for tests and restarts.
  void SetParticle(std::size_t index, const ParticleState& state);

  // Read-only state arrays (index order changes at neighbour rebuilds).
  const std::vector<double>& x() const;
  const std::vector<double>& y() const;
  const std::vector<double>& z() const;
  const std::vector<double>& vx() const;
  const std::vector<double>& vy() const;
  const std::vector<double>& vz() const;
  const std::vector<double>& radius() const;
  const std::vector<double>& mass() const;
  const std::vector<std::int64_t>& id() const;

  EnergyReport Energies() const;  // collective
  const EngineStats& stats() const;
  const std::vector<SinkCount>& sink_counts() const;
  const EngineOptions& options() const;
  const std::vector<Wall>& walls() const;

  // Full state (particles, contact history, time, counters) for checkpoint and restart, in the
  // order of one process: a state saved from N ranks loads on M. Both collective: rank 0 writes
  // (the others pass no file); every rank reads.
  void Save(H5File* file, const std::string& group) const;
  void Save(H5File& file, const std::string& group) const { Save(&file, group); }
  void Load(const H5File& file, const std::string& group);

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

// The co-rotating frame's pseudo-acceleration on a particle at r with velocity v (for tests
// and independent integrations): -2 Omega x v - Omega x (Omega x (r - r_axis)).
Eigen::Vector3d FrameAcceleration(const Eigen::Vector3d& omega_frame,
                                  const Eigen::Vector3d& axis_point, const Eigen::Vector3d& r,
                                  const Eigen::Vector3d& v);

}  // namespace chutelab::dem
