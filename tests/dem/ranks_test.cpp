// The engine over MPI ranks gives the bits of one process. Runs under `mpirun -np 2` (ctest does
// so; any count of two or more works); each rank also runs the one-process reference on
// MPI_COMM_SELF, so one launch compares both. Checks stay non-fatal: a rank that returned early
// would leave the other waiting in a collective.
#include <gtest/gtest.h>
#include <omp.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <numbers>
#include <string>
#include <vector>

#include "chutelab/core/hdf5.h"
#include "chutelab/dem/engine.h"
#include "chutelab/dem/ranks.h"
#include "chutelab/dem/scene.h"
#include "require.h"

namespace {

using namespace chutelab;
using namespace chutelab::dem;

std::string RankPath(const std::string& name) {
  return (std::filesystem::temp_directory_path() /
          ("chutelab_ranks_" + std::to_string(Ranks::World().rank()) + "_" + name))
      .string();
}

// ../shared/dem_bench: the periodic slice of the chute (14 060 particles), as bench/dem runs it.
struct Slice {
  EngineOptions options;
  std::vector<Wall> walls;
  std::vector<ParticleState> particles;
};

Slice BenchSlice(double rpm) {
  Slice s;
  const std::string gz = std::string(CHUTELAB_SHARED_DIR) + "/dem_bench/chute_init.data.gz";
  const std::string data = RankPath("chute_init.data");
  if (std::system(("gzip -dc '" + gz + "' > '" + data + "'").c_str()) != 0) return s;
  const double R = 0.035;
  for (const auto& p : ReadLammpsData(data)) s.particles.push_back(ChuteFromLammps(p, R));
  std::filesystem::remove(data);
  EngineOptions& o = s.options;
  o.integrator = Integrator::kVelocityVerlet;
  const double th = 25 * std::numbers::pi / 180;
  o.gravity = 9.81 * Eigen::Vector3d(0, -std::cos(th), std::sin(th));
  o.frame_omega = rpm * 2 * std::numbers::pi / 60 * Eigen::Vector3d(0, std::cos(th), -std::sin(th));
  o.axis_point = {0, R, 0};
  o.box_lo = {-0.04, -0.005, 0};
  o.box_hi = {0.04, 0.075, 0.2394};
  o.periodic_z = true;
  o.particle_particle.friction = 0.12;
  Wall cylinder;
  cylinder.kind = Wall::Kind::kCylinder;
  cylinder.point = {0, R, 0};
  cylinder.radius = R;
  cylinder.name = "cylinder";
  s.walls = {cylinder};
  return s;
}

// Bit for bit, in the same order.
void ExpectSameBits(const ParticleArrays& a, const ParticleArrays& b, const std::string& what) {
  ASSERT_EQ(a.size(), b.size()) << what;
  EXPECT_EQ(a.id, b.id) << what;
  const std::vector<double> ParticleArrays::*fields[] = {
      &ParticleArrays::x,  &ParticleArrays::y,  &ParticleArrays::z,
      &ParticleArrays::vx, &ParticleArrays::vy, &ParticleArrays::vz,
      &ParticleArrays::wx, &ParticleArrays::wy, &ParticleArrays::wz};
  int differing = 0;
  for (const auto field : fields) {
    const auto& u = a.*field;
    const auto& v = b.*field;
    for (std::size_t i = 0; i < u.size(); ++i) differing += std::memcmp(&u[i], &v[i], 8) != 0;
  }
  EXPECT_EQ(differing, 0) << what << ": values that differ in their bits";
}

TEST(DemRanks, RunsOnSeveralRanks) {
  ASSERT_GE(Ranks::World().size(), 2) << "this suite runs under mpirun -np 2 (see ctest)";
}

TEST(DemRanks, BenchSliceGivesTheBitsOfOneProcessAfter1000Steps) {
  const Slice s = BenchSlice(0);
  CHUTELAB_REQUIRE(s.particles.size() == 14060u, "../shared/dem_bench/chute_init.data.gz");
  omp_set_num_threads(1);
  Engine one(s.options, s.walls, {}, Ranks::Self());
  one.AddParticles(s.particles, false);
  one.Step(1000);
  const ParticleArrays reference = one.Gather();
  for (const int threads : {1, 2}) {
    omp_set_num_threads(threads);
    Engine spread(s.options, s.walls, {}, Ranks::World());
    spread.AddParticles(s.particles, false);
    spread.Step(1000);
    // Each rank holds a share (its slab and ghosts), not the whole state. (How large depends on
    // the ranks' measured speed, which a loaded machine changes.)
    EXPECT_GT(spread.size(), static_cast<std::size_t>(spread.stats().ghosts));
    EXPECT_LT(spread.size(), spread.total_size());
    EXPECT_EQ(spread.total_size(), s.particles.size());
    ExpectSameBits(spread.Gather(/*everywhere=*/true), reference,
                   "2 ranks x " + std::to_string(threads) + " threads");
  }
}

TEST(DemRanks, OtherContactOptionsAndSymplecticEulerGiveTheBitsOfOneProcess) {
  Slice s = BenchSlice(16);
  CHUTELAB_REQUIRE(s.particles.size() == 14060u, "../shared/dem_bench/chute_init.data.gz");
  s.options.integrator = Integrator::kSymplecticEuler;
  s.options.particle_particle.tangential = TangentialModel::kNone;
  s.options.particle_wall.damping = DampingModel::kNone;
  omp_set_num_threads(1);
  Engine one(s.options, s.walls, {}, Ranks::Self());
  one.AddParticles(s.particles, false);
  one.Step(500);
  omp_set_num_threads(2);
  Engine spread(s.options, s.walls, {}, Ranks::World());
  spread.AddParticles(s.particles, false);
  spread.Step(500);
  ExpectSameBits(spread.Gather(true), one.Gather(), "no tangential spring, no wall damping");
}

// The slab faces split the particles, not the length: a bed in the first quarter of a long box
// (not periodic) is shared evenly. Checked at the first rebuild, before any cost is
// measured (the measured costs then move the faces by the ranks' speed, which a test cannot fix).
TEST(DemRanks, SlabFacesFollowTheParticlesNotTheBox) {
  Slice s = BenchSlice(0);
  CHUTELAB_REQUIRE(s.particles.size() == 14060u, "../shared/dem_bench/chute_init.data.gz");
  s.options.periodic_z = false;
  s.options.box_hi.z() = 1.0;
  omp_set_num_threads(1);
  Engine spread(s.options, s.walls, {}, Ranks::World());
  spread.AddParticles(s.particles, false);
  const std::int64_t ghosts = spread.stats().ghosts;
  const double owned = static_cast<double>(spread.size()) - static_cast<double>(ghosts);
  EXPECT_NEAR(owned / static_cast<double>(spread.total_size()), 1.0 / Ranks::World().size(), 0.03)
      << "rank " << Ranks::World().rank();
  // The ghosts are the next rank's first layer (about 195 particles); the last rank has none.
  const bool last = Ranks::World().rank() == Ranks::World().size() - 1;
  EXPECT_EQ(ghosts > 0, !last);
  EXPECT_LT(ghosts, 400);
}

// The slice in the frame co-rotating at 16 rpm, with a feed (slabs of new particles above the
// bed every 100 steps, where free) and a sink (a half-space that the bed's upper edge crosses).
ParticleArrays FedAndDrained(const Ranks& ranks, int threads, std::vector<SinkCount>* sinks,
                             std::int64_t* escaped) {
  omp_set_num_threads(threads);
  const Slice s = BenchSlice(16);
  Sink sink{{0.028, 0, 0}, {1, 0, 0}, "side"};
  Engine engine(s.options, s.walls, {sink}, ranks);
  engine.AddParticles(s.particles, false);
  std::int64_t next_id = 1000000;
  for (int round = 0; round < 6; ++round) {
    std::vector<ParticleState> batch;
    for (int k = 0; k < 40; ++k) {
      ParticleState p;
      p.position = {-0.012 + 0.006 * (k % 5), 0.05, 0.01 + 0.027 * (k / 5) + 0.002 * round};
      p.velocity = {0, -0.5, 1.0};
      p.radius = 1.5e-3;
      p.density = 2550;
      if (!engine.IsFree(p.position, p.radius, 1e-4)) continue;
      p.id = next_id++;
      batch.push_back(p);
    }
    engine.AddParticles(batch, false);
    engine.Step(100);
  }
  *sinks = engine.sink_counts();
  *escaped = engine.stats().escaped;
  return engine.Gather(/*everywhere=*/true);
}

TEST(DemRanks, RotatingSliceWithFeedAndSinkGivesTheBitsOfOneProcess) {
  CHUTELAB_REQUIRE(BenchSlice(16).particles.size() == 14060u,
                   "../shared/dem_bench/chute_init.data.gz");
  std::vector<SinkCount> sinks_one, sinks_two;
  std::int64_t escaped_one = 0, escaped_two = 0;
  const ParticleArrays reference = FedAndDrained(Ranks::Self(), 1, &sinks_one, &escaped_one);
  EXPECT_GT(reference.size(), 14060u - sinks_one[0].particles);  // the feed added some
  EXPECT_GT(sinks_one[0].particles, 0) << "the sink took none: the case does not test it";
  for (const int threads : {1, 2}) {
    const ParticleArrays spread = FedAndDrained(Ranks::World(), threads, &sinks_two, &escaped_two);
    ExpectSameBits(spread, reference, "2 ranks x " + std::to_string(threads) + " threads");
    EXPECT_EQ(sinks_two[0].particles, sinks_one[0].particles);
    EXPECT_EQ(std::memcmp(&sinks_two[0].mass, &sinks_one[0].mass, 8), 0);
    EXPECT_EQ(escaped_two, escaped_one);
  }
}

TEST(DemRanks, CheckpointOfTwoRanksContinuesWithTheBitsOnOne) {
  const Slice s = BenchSlice(16);
  CHUTELAB_REQUIRE(s.particles.size() == 14060u, "../shared/dem_bench/chute_init.data.gz");
  omp_set_num_threads(1);
  const Ranks world = Ranks::World();
  const std::string path = (std::filesystem::temp_directory_path() / "chutelab_ranks_state.h5")
                               .string();  // rank 0 writes, every rank reads
  {
    Engine spread(s.options, s.walls, {}, world);
    spread.AddParticles(s.particles, false);
    spread.Step(300);
    spread.Rebuild();
    std::optional<H5File> file;
    if (world.root()) file.emplace(H5File::Create(path));
    spread.Save(file ? &*file : nullptr, "state");
    if (file) file->Close();
  }
  world.Any(false);  // the file is complete before anyone reads it
  Engine one(s.options, s.walls, {}, Ranks::Self());
  one.AddParticles(s.particles, false);
  one.Step(300);
  one.Rebuild();
  one.Step(300);
  Engine restarted(s.options, s.walls, {}, Ranks::Self());
  restarted.Load(H5File::OpenReadOnly(path), "state");
  restarted.Step(300);
  ExpectSameBits(restarted.Gather(), one.Gather(), "saved by 2 ranks, continued on 1");
  // And back: the one-process checkpoint continued on two ranks.
  Engine spread_again(s.options, s.walls, {}, world);
  spread_again.Load(H5File::OpenReadOnly(path), "state");
  spread_again.Step(300);
  ExpectSameBits(spread_again.Gather(true), one.Gather(), "saved by 2 ranks, continued on 2");
  world.Any(false);
  if (world.root()) std::filesystem::remove(path);
}

class FailurePrinter : public testing::EmptyTestEventListener {
  void OnTestPartResult(const testing::TestPartResult& result) override {
    if (!result.failed()) return;
    std::fprintf(stderr, "rank %d: %s:%d: %s\n", Ranks::World().rank(), result.file_name(),
                 result.line_number(), result.summary());
  }
};

}  // namespace

int main(int argc, char** argv) {
  const chutelab::dem::MpiSession mpi(&argc, &argv);
  testing::InitGoogleTest(&argc, argv);
  if (!chutelab::dem::Ranks::World().root()) {
    // Rank 0 prints the run; the others only their failures.
    auto& listeners = testing::UnitTest::GetInstance()->listeners();
    delete listeners.Release(listeners.default_result_printer());
    listeners.Append(new FailurePrinter);
  }
  return RUN_ALL_TESTS();
}
