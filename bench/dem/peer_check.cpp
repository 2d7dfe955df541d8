// Side-by-side with LAMMPS on ../shared/dem_bench: the same initial state (chute_init.data,
// LAMMPS frame turned into the chute frame), the same forces (gran/hooke/history coefficients
// from params.py, velocity Verlet as nve/sphere), 2000 warm-up + 5000 timed steps.
// Prints kinetic energy, mean v_z and particle-steps/s per thread count.
//   dem_peer_check DATA_FILE [threads...] [--steps W N] [--skin S]   (DATA_FILE unpacked from
//                                              the .gz; S the Verlet skin in m, default 3e-4)
//   dem_peer_check DATA_FILE [threads...] --rpm R  the same in the frame co-rotating at R rpm
//                                              about the lab vertical (our rotating path: no
//                                              LAMMPS counterpart, for its cost only)
//   dem_peer_check DATA_FILE --soft KN NDT T   softer spring: k_n = KN, dt = t_c / NDT, T seconds
//                                              (the soft_summary.md table)
//   mpirun -np N dem_peer_check DATA_FILE ...  over N ranks (rank 0 prints; the figures are of
//                                              the whole run, the CPU time rank 0's)
#include <omp.h>
#include <time.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <numbers>
#include <vector>

#include "chutelab/dem/engine.h"
#include "chutelab/dem/scene.h"

using namespace chutelab::dem;

int main(int argc, char** argv) {
  const MpiSession mpi(&argc, &argv);
  const Ranks ranks = Ranks::World();
  if (argc < 2) {
    std::fprintf(stderr, "usage: dem_peer_check chute_init.data [threads...] [--steps W N]\n");
    return 2;
  }
  std::vector<int> threads;
  int warm = 2000, timed = 5000;
  double soft_kn = 0, soft_ndt = 0, soft_time = 0, skin = 3e-4, rpm = 0;
  for (int k = 2; k < argc; ++k) {
    if (std::string(argv[k]) == "--soft" && k + 3 < argc) {
      soft_kn = std::atof(argv[k + 1]);
      soft_ndt = std::atof(argv[k + 2]);
      soft_time = std::atof(argv[k + 3]);
      k += 3;
    } else if (std::string(argv[k]) == "--rpm" && k + 1 < argc) {
      rpm = std::atof(argv[++k]);
    } else if (std::string(argv[k]) == "--skin" && k + 1 < argc) {
      skin = std::atof(argv[++k]);
    } else if (std::string(argv[k]) == "--steps" && k + 2 < argc) {
      warm = std::atoi(argv[k + 1]);
      timed = std::atoi(argv[k + 2]);
      k += 2;
    } else {
      threads.push_back(std::atoi(argv[k]));
    }
  }
  if (threads.empty()) threads = {1};
  const double R = 0.035, L = 0.2394;
  const auto lammps = ReadLammpsData(argv[1]);
  std::vector<ParticleState> particles;
  for (const auto& p : lammps) particles.push_back(ChuteFromLammps(p, R));

  EngineOptions o;
  o.integrator = Integrator::kVelocityVerlet;
  o.dt = 2.5e-6;
  o.skin = skin;
  const double th = 25 * std::numbers::pi / 180;
  o.gravity = 9.81 * Eigen::Vector3d(0, -std::cos(th), std::sin(th));
  o.frame_omega = rpm * 2 * std::numbers::pi / 60 * Eigen::Vector3d(0, std::cos(th), -std::sin(th));
  o.box_lo = {-0.04, -0.005, 0};
  o.box_hi = {0.04, 0.075, L};
  o.periodic_z = true;
  o.k_n_particle = o.k_n_wall = 7.0e4;
  o.particle_particle.friction = 0.12;
  o.particle_wall.friction = 0.22;
  if (soft_kn > 0) {
    o.k_n_particle = o.k_n_wall = soft_kn;
    const double m = 2550 * std::numbers::pi / 6 * 27e-9;
    const auto c = CoefficientsFromRestitution(o.particle_particle, soft_kn, m / 2);
    o.dt = ContactTime(c.k_n, c.eta_n, m / 2) / soft_ndt;
    warm = 0;
    timed = static_cast<int>(std::round(soft_time / o.dt));
  }
  Wall cylinder;
  cylinder.kind = Wall::Kind::kCylinder;
  cylinder.point = {0, R, 0};
  cylinder.radius = R;
  cylinder.name = "cylinder";

  for (int t : threads) {
    omp_set_num_threads(t);
    Engine engine(o, {cylinder});
    engine.AddParticles(particles, /*check_overlap=*/false);
    engine.Step(warm);
    // Process CPU time beside wall time: on a shared machine the CPU time of a 1-thread run is
    // the figure to compare (LAMMPS prints its %CPU, run_peer_bench.sh turns it into seconds).
    auto cpu_now = [] {
      timespec ts;
      clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
      return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
    };
    const EngineStats::PhaseSeconds before = engine.stats().seconds;
    const double sent_before = engine.stats().sent_bytes;
    ranks.Any(false);  // every rank starts the clock together
    const double cpu_start = cpu_now();
    const auto start = std::chrono::steady_clock::now();
    engine.Step(timed);
    ranks.Any(false);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    const double cpu_seconds = cpu_now() - cpu_start;
    // Over all ranks: the bytes sent, the ghosts held, the listed pairs and the moves.
    const double sent_per_step =
        static_cast<double>(ranks.Sum(std::llround(engine.stats().sent_bytes - sent_before))) /
        timed;
    const long long ghosts = ranks.Sum(engine.stats().ghosts);
    const long long all_pairs = ranks.Sum(engine.stats().pairs);
    const long long moved = ranks.Sum(engine.stats().moved);
    const ParticleArrays state = engine.Gather();
    if (!ranks.root()) continue;
    const std::size_t count = state.size();
    double ke = 0, vz = 0, rot = 0;
    for (std::size_t i = 0; i < count; ++i) {
      ke += 0.5 * state.mass[i] *
            (state.vx[i] * state.vx[i] + state.vy[i] * state.vy[i] + state.vz[i] * state.vz[i]);
      vz += state.vz[i];
      const double w2 =
          state.wx[i] * state.wx[i] + state.wy[i] * state.wy[i] + state.wz[i] * state.wz[i];
      rot += 0.5 * 0.4 * state.mass[i] * state.radius[i] * state.radius[i] * w2;
    }
    vz /= static_cast<double>(count);
    if (soft_kn > 0) {
      std::printf(
          "soft k_n %.3g N/m  dt %.3g s  steps %d  loop %.2f s  ms/step %.3f  "
          "rebuilds %lld  vz %.4f m/s  KE %.4f J  rot KE %.5f J  max_overlap %.3g d\n",
          soft_kn, o.dt, timed, seconds, 1e3 * seconds / timed,
          static_cast<long long>(engine.stats().rebuilds), vz, ke, rot,
          engine.stats().max_overlap / 3e-3);
      continue;
    }
    std::printf(
        "ranks %d  ghosts %lld  sent/step %.0f B  pairs_all_ranks %lld  moved %lld  threads %d  "
        "particles %zu  steps %d+%d  KE "
        "%.6f J  mean_vz %.6f m/s  loop %.3f s  "
        "particle-steps/s %.4g  cpu %.3f s  cpu_psteps %.4g  rebuilds %lld  pairs %lld  active "
        "%lld "
        "(lists %lld)  contacts "
        "%lld  wall_contacts %lld  "
        "max_overlap %.3g d  seconds: pairs %.3f walls %.3f scatter %.3f integrate %.3f "
        "rebuild %.3f exchange %.3f\n",
        ranks.size(), ghosts, sent_per_step, all_pairs, moved, t, count, warm, timed, ke, vz,
        seconds, static_cast<double>(count) * timed / seconds, cpu_seconds,
        static_cast<double>(count) * timed / cpu_seconds,
        static_cast<long long>(engine.stats().rebuilds),
        static_cast<long long>(engine.stats().pairs),
        static_cast<long long>(engine.stats().active_pairs),
        static_cast<long long>(engine.stats().active_lists),
        static_cast<long long>(engine.stats().contacts),
        static_cast<long long>(engine.stats().wall_contacts), engine.stats().max_overlap / 3e-3,
        engine.stats().seconds.pairs - before.pairs, engine.stats().seconds.walls - before.walls,
        engine.stats().seconds.scatter - before.scatter,
        engine.stats().seconds.integrate - before.integrate,
        engine.stats().seconds.rebuild - before.rebuild,
        engine.stats().seconds.exchange - before.exchange);
    std::fflush(stdout);
  }
  return 0;
}
