// A rotating-chute scene read from YAML (the `dem:` section), and the run that feeds it,
// removes the outflow, decides when the flow is steady, averages the fields the experiment
// sees, and writes the run file of DESIGN.md.
//
//   SceneOptions scene = SceneOptions::FromConfig(config.Root().Child("dem"));
//   RunSummary summary = RunScene(scene, "run.h5", progress, config.EffectiveYaml());
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <string>
#include <vector>

#include "chutelab/core/config.h"
#include "chutelab/core/progress.h"
#include "chutelab/dem/engine.h"

namespace chutelab::dem {

// The chute in the chute frame of DESIGN.md: z down the axis, x across, y up from the lowest
// line of the semi-cylinder, whose axis is at (0, radius).
struct ChuteOptions {
  double radius = 0.035;        // m
  double inclination_deg = 25;  // theta
  double z_start = -0.1;        // the closed upper end (a plane wall), m
  double z_outlet = 0.8;        // the outlet plane: particles beyond are counted out, m
  double z_axis = -0.035;       // rotation axis through (0, 0, z_axis), m
  double rpm = 0;               // table rotation, + = counter-clockwise seen from above
  bool IsValid(std::string* why) const;
};

// A slab's sphere that the bed still covers: `defer` places the slab's free spheres, keeps the
// blocked mass owed and tries again one slab period later; `drop` places the free ones on
// schedule and forgets the rest, as LIGGGHTS's `delete_atoms overlap` does (a slightly lower
// mass flow, ~1.5 % on the paper's chute).
enum class BlockedFeed { kDefer, kDrop };
inline constexpr EnumNames<BlockedFeed, 2> kBlockedFeedNames{
    {{"defer", BlockedFeed::kDefer}, {"drop", BlockedFeed::kDrop}}};

// bcc-lattice insertion of whole slabs in a rectangle near the top at a mass flow rate.
struct FeedOptions {
  double mass_rate = 2.9;                                 // kg/s; 0 = no feeding
  double x_min = -0.025, x_max = 0.025;                   // m
  double y_min = 0.002, y_max = 0.03;                     // m
  double z = -0.09;                                       // plane of the slab's upstream face, m
  Eigen::Vector3d velocity = Eigen::Vector3d(0, 0, 1.5);  // initial velocity, m/s
  // Lattice nearest-neighbour distance = diameter (1 + gap); a negative gap would overlap.
  double lattice_gap = 0.02;
  double tracer_fraction = 0;  // share of inserted particles flagged as tracers
  // 0: every slab on the lattice. Otherwise each particle is moved along z by up to
  // +-0.45 gap d, a hash of (seed, id): another seed gives the same flow with other particle
  // paths (run-to-run scatter), and a restart repeats it without a generator state.
  std::int64_t seed = 0;
  BlockedFeed blocked = BlockedFeed::kDefer;
  bool IsValid(std::string* why) const;
  void Read(const ConfigNode& node);  // the `dem.feed` keys over these values
  // Particle `id` (1, 2, ... in insertion order) is a tracer: every round(1 / tracer_fraction)-th.
  bool IsTracer(std::int64_t id) const;
  // The z displacement of particle `id` at insertion (0 without a seed), m.
  double Jitter(std::int64_t id, double diameter) const;
};

struct RunOptions {
  double end_time = 6;             // s
  bool stop_when_steady = false;   // stop once steady and averaged
  double steady_window = 0.25;     // s; outflow rate and hold-up compared over two windows
  double steady_tolerance = 0.03;  // relative
  double average_time = 1.0;       // s of averaging (after steady, or before end_time)
  double sample_interval = 2e-3;   // s between samples of fields, outflow and tracers
  // s between tracer samples (the PTV cameras' frame period, e.g. 5e-4 for 2000 fps);
  // 0 = sample tracers with the fields every sample_interval.
  double tracer_interval = 0;
  double snapshot_interval = 0.5;  // s; 0 = only the final state
  // Every particle whose centre lies in a box, at the cameras' frame period, over the first
  // `duration` s of averaging: what a render of every bead needs (`render dem`'s bead
  // recording), exact, not interpolated. views/NNNNNN/{position, velocity, radius, id}, 56 bytes a
  // particle a frame (the paper's 2000 fps over a 60 mm station: ~3000 beads, 0.17 MB a frame).
  struct View {
    double interval = 0;  // s between frames; 0 = none
    double duration = 0.1;
    Eigen::Vector3d box_min = Eigen::Vector3d::Constant(-1e9);  // chute frame, m
    Eigen::Vector3d box_max = Eigen::Vector3d::Constant(1e9);
    bool Contains(const Eigen::Vector3d& p) const {
      return (p.array() >= box_min.array()).all() && (p.array() <= box_max.array()).all();
    }
  } view;
  double checkpoint_interval = 0;   // s; 0 = none
  double progress_interval = 0.01;  // s of simulated time
  bool IsValid(std::string* why) const;
};

struct FieldOptions {
  int nx = 28, ny = 20, nz = 150;  // the paper's averaging grid over x, y, z
  bool IsValid(std::string* why) const;
};

struct SceneOptions {
  EngineOptions engine;
  ChuteOptions chute;
  FeedOptions feed;
  RunOptions run;
  FieldOptions fields;
  double particle_diameter = 3e-3;  // m
  double particle_density = 2550;   // kg/m^3
  // Optional soft-spring choice: k_n from a maximum overlap (fraction of d) at impact_speed,
  // and dt = t_c / steps_per_contact. 0 keeps the given k_n / dt.
  double max_overlap = 0;
  double impact_speed = 2;
  double steps_per_contact = 0;

  // Reads the `dem` section; the engine's gravity and rotation follow from the chute.
  static SceneOptions FromConfig(const ConfigNode& dem);
  bool IsValid(std::string* why) const;
  // Fills engine.gravity/frame_omega/axis_point/box and the soft-spring choice.
  void Derive();
};

struct RunSummary {
  double simulated_time = 0;  // s
  std::int64_t steps = 0;
  double wall_seconds = 0;
  double particle_steps_per_second = 0;
  std::int64_t inserted = 0;
  std::int64_t feed_blocked = 0;  // slab sites the bed covered when their slab came
  std::int64_t out_outlet = 0;
  std::int64_t out_rim = 0;
  std::int64_t escaped = 0;
  std::int64_t in_chute = 0;
  double mass_rate_out = 0;  // kg/s over the averaging interval
  bool steady = false;
  double steady_time = -1;
  double average_from = 0, average_to = 0;
  std::int64_t view_frames = 0, view_particles = 0;  // dem.run.view: frames, particle records
  std::string stop_reason;
  std::vector<std::string> warnings;
  std::string BriefReport() const;
};

// The feed's slab: bcc positions (two layers, one cube edge deep along z) inside the feed
// rectangle and the chute, the slab's depth along z in *slab_depth (m).
std::vector<Eigen::Vector3d> FeedSlab(const SceneOptions& scene, double* slab_depth);

// What a restart may change besides dem.run and dem.fields: nothing (it continues the same
// run), or also dem.rpm (it starts from the state of a neighbouring rate, e.g. a steady 8 rpm
// bed for a 16 rpm run; positions, velocities relative to the table, spins and contact history
// are taken as they are, and the new rate's frame forces act from the first step).
enum class RestartScene { kSame, kOtherRate };

// Runs the scene, writing `out_path` (HDF5) and `out_path` with .xdmf. `restart_path`: a
// checkpoint written by an earlier run of the same scene (`restart_scene`: or of the same scene
// at another rate).
RunSummary RunScene(const SceneOptions& scene, const std::string& out_path,
                    const ProgressCallback& progress = {}, const std::string& config_yaml = "",
                    const std::string& restart_path = "",
                    RestartScene restart_scene = RestartScene::kSame);

// Reads a LAMMPS data file (atom_style sphere: id type diameter density x y z, plus
// Velocities id vx vy vz wx wy wz); gzip is not handled here, pass the unpacked file.
std::vector<ParticleState> ReadLammpsData(const std::string& path);

// LAMMPS dem_bench frame -> chute frame: x_chute = -y, y_chute = x + R, z_chute = z (a proper
// rotation; gravity (-cos, 0, sin) becomes (0, -cos, sin)).
ParticleState ChuteFromLammps(const ParticleState& lammps, double radius);

}  // namespace chutelab::dem
