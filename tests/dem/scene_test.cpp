// Scene files, feeding, outflow, run outputs, checkpoint/restart and the LAMMPS import.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <numbers>

#include "chutelab/core/config.h"
#include "chutelab/core/error.h"
#include "chutelab/core/hdf5.h"
#include "chutelab/dem/run_file.h"
#include "chutelab/dem/scene.h"
#include "require.h"

namespace chutelab::dem {
namespace {

std::string Sci(double v) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%.3e", v);
  return buffer;
}

std::string TempPath(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("chutelab_dem_" + name)).string();
}

// A short chute (outlet 5 cm below the feed) with a soft spring: particles leave within 0.1 s.
const char* kShortScene = R"(
dem:
  rpm: 16
  chute: {z_start: -0.05, z_outlet: 0.03}
  stiffness: {max_overlap: 0.02, impact_speed: 2.0, steps_per_contact: 20}
  feed: {mass_rate: 0.2, x_min: -0.01, x_max: 0.01, y_min: 0.002, y_max: 0.012, z: -0.045,
         velocity: [0, 0, 1.0], tracer_fraction: 0.05}
  run: {end_time: 0.12, average_time: 0.04, sample_interval: 0.002, snapshot_interval: 0.05}
  fields: {nx: 28, ny: 20, nz: 20}
)";

SceneOptions Scene(const std::string& yaml, const std::vector<std::string>& overrides = {}) {
  Config config = Config::FromString(yaml, "scene.yaml");
  config.ApplyOverrides(overrides);
  SceneOptions scene = SceneOptions::FromConfig(config.Root().Child("dem"));
  config.CheckUnknownKeys();
  return scene;
}

// The short scene with `overrides` in *scene, and its effective configuration (what a run
// writes beside its output and a restart checks against).
std::string EffectiveScene(const std::vector<std::string>& overrides, SceneOptions* scene) {
  Config config = Config::FromString(kShortScene, "scene.yaml");
  config.ApplyOverrides(overrides);
  *scene = SceneOptions::FromConfig(config.Root().Child("dem"));
  config.CheckUnknownKeys();
  return config.EffectiveYaml();
}

TEST(DemScene, PaperSceneHoldsTable1) {
  const std::string path =
      std::string(CHUTELAB_SOURCE_DIR) + "/data_samples/scenes/shirsath2015.yaml";
  Config config = Config::Load(path);
  config.ApplyOverride("dem.rpm=16");
  const SceneOptions s = SceneOptions::FromConfig(config.Root().Child("dem"));
  EXPECT_NO_THROW(config.CheckUnknownKeys());
  EXPECT_DOUBLE_EQ(s.chute.rpm, 16);
  EXPECT_DOUBLE_EQ(s.chute.z_outlet - s.chute.z_start, 0.9);
  EXPECT_DOUBLE_EQ(s.chute.inclination_deg, 25);
  EXPECT_DOUBLE_EQ(s.particle_diameter, 3e-3);
  EXPECT_DOUBLE_EQ(s.particle_density, 2550);
  EXPECT_DOUBLE_EQ(s.engine.particle_particle.restitution_normal, 0.97);
  EXPECT_DOUBLE_EQ(s.engine.particle_wall.restitution_tangential, 0.33);
  EXPECT_DOUBLE_EQ(s.engine.particle_particle.friction, 0.12);
  EXPECT_DOUBLE_EQ(s.engine.particle_wall.friction, 0.22);
  EXPECT_DOUBLE_EQ(s.feed.mass_rate, 2.9);
  EXPECT_DOUBLE_EQ(s.engine.dt, 2.5e-6);
  EXPECT_DOUBLE_EQ(s.run.end_time, 6.0);
  EXPECT_EQ(s.fields.nx * 1000000 + s.fields.ny * 1000 + s.fields.nz, 28020150);
  // Omega along the lab vertical (0, cos 25, -sin 25) at 16 rpm.
  const double w = 16 * 2 * std::numbers::pi / 60;
  EXPECT_NEAR(s.engine.frame_omega.y(), w * std::cos(25 * std::numbers::pi / 180), 1e-12);
  EXPECT_NEAR(s.engine.gravity.z(), 9.81 * std::sin(25 * std::numbers::pi / 180), 1e-12);
  // And it runs (the feed checks happen when the run starts): the first slabs of a short run.
  for (const char* key : {"dem.run.end_time=0.01", "dem.run.average_time=0.005",
                          "dem.run.snapshot_interval=0", "dem.run.checkpoint_interval=0"}) {
    config.ApplyOverride(key);
  }
  const RunSummary summary =
      RunScene(SceneOptions::FromConfig(config.Root().Child("dem")), TempPath("paper_start.h5"));
  EXPECT_GT(summary.inserted, 500);  // 245 per slab, one slab every 3 ms
}

TEST(DemScene, UnknownKeysAndBadValuesAreNamed) {
  EXPECT_THROW(Scene(kShortScene, {"dem.feed.rate=2"}), InputError);
  try {
    Scene(kShortScene, {"dem.contact.particle_wall.e_n=1.5"});
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("particle_wall.e_n"), std::string::npos) << e.what();
  }
  try {
    Scene(kShortScene, {"dem.integrator=leapfrog"});
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("velocity_verlet"), std::string::npos) << e.what();
  }
}

TEST(DemScene, ExtremeRotationRateIsRefusedByName) {
  try {
    Scene(kShortScene, {"dem.rpm=5000"});
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("dem.rpm = 5000"), std::string::npos) << e.what();
  }
  EXPECT_NO_THROW(Scene(kShortScene, {"dem.rpm=-600"}));
}

TEST(DemScene, OverlappingFeedLatticeIsRefused) {
  try {
    Scene(kShortScene, {"dem.feed.lattice_gap=-0.1"});
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("overlapping insertion"), std::string::npos) << e.what();
  }
  // Feeding too fast for the insertion velocity would stack slabs into each other.
  const SceneOptions fast = Scene(kShortScene, {"dem.feed.mass_rate=5"});
  EXPECT_THROW(RunScene(fast, TempPath("fast.h5")), InputError);
}

TEST(DemScene, FeedSeedDisplacesWithinTheLatticeGap) {
  FeedOptions feed;
  EXPECT_EQ(feed.Jitter(12345, 3e-3), 0);  // no seed: the lattice as is
  feed.seed = 2;
  const double bound = 0.45 * feed.lattice_gap * 3e-3;
  double sum = 0, largest = 0;
  for (std::int64_t id = 1; id <= 100000; ++id) {
    const double j = feed.Jitter(id, 3e-3);
    ASSERT_LE(std::abs(j), bound) << id;
    sum += j;
    largest = std::max(largest, std::abs(j));
  }
  EXPECT_NEAR(sum / 100000, 0, 0.01 * bound);  // uniform: mean 0 within 3 standard errors
  EXPECT_GT(largest, 0.99 * bound);
  FeedOptions other = feed;
  other.seed = 3;
  EXPECT_NE(feed.Jitter(7, 3e-3), other.Jitter(7, 3e-3));
  EXPECT_THROW(Scene(kShortScene, {"dem.feed.seed=-1"}), InputError);
}

TEST(DemRun, AnotherFeedSeedGivesOtherPathsOfTheSameFlow) {
  const std::vector<std::string> common = {"dem.run.end_time=0.05", "dem.run.snapshot_interval=0"};
  std::vector<std::string> seeded = common;
  seeded.push_back("dem.feed.seed=5");
  const RunSummary a = RunScene(Scene(kShortScene, common), TempPath("seed0.h5"));
  const RunSummary b = RunScene(Scene(kShortScene, seeded), TempPath("seed5.h5"));
  EXPECT_EQ(a.inserted, b.inserted);
  const H5File fa = H5File::OpenReadOnly(TempPath("seed0.h5"));
  const H5File fb = H5File::OpenReadOnly(TempPath("seed5.h5"));
  const Snapshot sa = ReadSnapshot(fa, ReadRunInfo(fa).snapshots.back().name);
  const Snapshot sb = ReadSnapshot(fb, ReadRunInfo(fb).snapshots.back().name);
  ASSERT_FALSE(sa.id.empty());
  ASSERT_FALSE(sb.id.empty());
  double moved = 0, vz_a = 0, vz_b = 0;
  for (std::size_t i = 0; i < sa.size(); ++i) vz_a += sa.velocity[3 * i + 2] / sa.size();
  for (std::size_t i = 0; i < sb.size(); ++i) vz_b += sb.velocity[3 * i + 2] / sb.size();
  std::map<std::int64_t, std::size_t> index_b;
  for (std::size_t j = 0; j < sb.size(); ++j) index_b[sb.id[j]] = j;
  for (std::size_t i = 0; i < sa.size(); ++i) {
    const auto it = index_b.find(sa.id[i]);
    if (it == index_b.end()) continue;
    for (int c = 0; c < 3; ++c) {
      moved = std::max(moved, std::abs(sa.position[3 * i + c] - sb.position[3 * it->second + c]));
    }
  }
  EXPECT_GT(moved, 1e-5);                          // other paths...
  EXPECT_NEAR(vz_b, vz_a, 0.05 * std::abs(vz_a));  // ...of the same flow
}

// A level chute fed slowly: the first slabs come to rest under the feed and block the next
// ones. `drop` (LIGGGHTS's feed) tries every slab on schedule and loses its blocked sites;
// `defer` owes them and never inserts more than the feed rate owes.
TEST(DemRun, ABlockedFeedDropsOrDefersItsSpheres) {
  const char* level = R"(
dem:
  rpm: 0
  chute: {z_start: -0.05, z_outlet: 0.03, inclination_deg: 0}
  stiffness: {max_overlap: 0.02, impact_speed: 2.0, steps_per_contact: 20}
  feed: {mass_rate: 0.02, x_min: -0.01, x_max: 0.01, y_min: 0.002, y_max: 0.012, z: -0.045,
         velocity: [0, 0, 0.1]}
  run: {end_time: 0.4, average_time: 0.1, sample_interval: 0.002, snapshot_interval: 0}
  fields: {nx: 28, ny: 20, nz: 20}
)";
  const SceneOptions drop = Scene(level, {"dem.feed.blocked=drop"});
  double depth = 0;
  const double sites = static_cast<double>(FeedSlab(drop, &depth).size());
  const double m =
      drop.particle_density * std::numbers::pi / 6 * std::pow(drop.particle_diameter, 3);
  const RunSummary dropped = RunScene(drop, TempPath("drop.h5"));
  const double owed = 0.02 * dropped.simulated_time;  // kg over the run
  const double slabs = std::floor(owed / (sites * m) + 1e-9);
  EXPECT_GT(dropped.feed_blocked, 0);
  EXPECT_EQ(static_cast<double>(dropped.inserted + dropped.feed_blocked), slabs * sites);
  EXPECT_NE(dropped.BriefReport().find("feed sites blocked"), std::string::npos);

  const RunSummary deferred = RunScene(Scene(level), TempPath("defer.h5"));
  EXPECT_GT(deferred.feed_blocked, 0);
  EXPECT_LE(static_cast<double>(deferred.inserted) * m, owed + 1e-12);
  EXPECT_THROW(Scene(level, {"dem.feed.blocked=delete"}), InputError);
}

TEST(DemRun, FeedsOutflowsAndWritesTheRunFile) {
  const SceneOptions scene = Scene(kShortScene);
  const std::string path = TempPath("run.h5");
  int calls = 0;
  const RunSummary summary = RunScene(scene, path, [&](const ProgressEvent&) {
    ++calls;
    return true;
  });
  EXPECT_GT(calls, 5);
  // Mass balance of the particle count, and the feed rate within one slab.
  EXPECT_EQ(summary.inserted,
            summary.in_chute + summary.out_outlet + summary.out_rim + summary.escaped);
  const double m = 2550 * std::numbers::pi / 6 * 27e-9;
  EXPECT_NEAR(summary.inserted * m, 0.2 * 0.12, 0.2 * 0.12 * 0.15);
  EXPECT_GT(summary.out_outlet, 50);
  EXPECT_GT(summary.mass_rate_out, 0.1);
  EXPECT_EQ(summary.escaped, 0);

  const H5File file = H5File::OpenReadOnly(path);
  EXPECT_EQ(file.GetStringAttribute("/", "kind"), "dem_run");
  const RunInfo info = ReadRunInfo(file);
  ASSERT_GE(info.snapshots.size(), 3u);
  EXPECT_NEAR(info.snapshots.back().time_s, 0.12, 1e-4);
  const Snapshot last = ReadSnapshot(file, info.snapshots.back().name);
  EXPECT_EQ(last.size(), static_cast<std::size_t>(summary.in_chute));
  const RunFields fields = ReadRunFields(file);
  EXPECT_EQ(fields.x.size(), 28u);
  EXPECT_EQ(fields.y.size(), 20u);
  EXPECT_EQ(fields.z.size(), 20u);
  EXPECT_EQ(fields.solid_fraction.size(), 20u * 20u * 28u);
  const auto& height = fields.bed_height;
  double phi_max = 0, h_max = 0;
  for (double f : fields.solid_fraction) phi_max = std::max(phi_max, f);
  int valid_columns = 0;
  for (std::size_t c = 0; c < height.size(); ++c) {
    if (!fields.bed_height_valid[c]) continue;
    ++valid_columns;
    h_max = std::max(h_max, height[c]);
    EXPECT_TRUE(std::isfinite(fields.surface_velocity_z[c]));
  }
  EXPECT_GT(phi_max, 0.1);
  EXPECT_LE(phi_max, 1.0);
  EXPECT_GT(valid_columns, 20);
  EXPECT_GT(h_max, 0.002);
  EXPECT_LT(h_max, 0.035);
  // The temporal spread of each sample's bed height, where the bed stood in enough samples.
  ASSERT_EQ(fields.bed_height_std.size(), height.size());
  double std_max = 0;
  for (std::size_t c = 0; c < height.size(); ++c) {
    EXPECT_GE(fields.bed_height_std[c], 0);
    if (fields.bed_height_samples[c] < 2) {
      EXPECT_EQ(fields.bed_height_std[c], 0);
    }
    std_max = std::max(std_max, fields.bed_height_std[c]);
  }
  EXPECT_GT(std_max, 0);
  EXPECT_LT(std_max, 0.035);
  EXPECT_GT(file.Shape("outflow/mass_rate")[0], 50u);
  EXPECT_FALSE(ReadRunTracers(file).id.empty());
  EXPECT_TRUE(std::filesystem::exists(path + ".xdmf"));
}

// dem.run.view: every particle in the box at the frame period from the start of averaging; with
// snapshots at the same period, each frame is its snapshot's state restricted to the box.
TEST(DemRun, ViewFramesHoldEveryParticleInTheBoxAtTheFramePeriod) {
  const SceneOptions scene = Scene(
      kShortScene, {"dem.run.view.interval=0.002", "dem.run.view.duration=0.02",
                    "dem.run.view.box_min=[-0.02, 0, -0.03]",
                    "dem.run.view.box_max=[0.02, 0.02, 0.01]", "dem.run.snapshot_interval=0.002"});
  const std::string path = TempPath("view.h5");
  const RunSummary summary = RunScene(scene, path);
  const H5File file = H5File::OpenReadOnly(path);
  const RunInfo info = ReadRunInfo(file);
  const double dt = file.GetDoubleAttribute("/", "dt");
  const double period = std::round(0.002 / dt) * dt;
  // From the start of averaging, every period, for 0.02 s.
  ASSERT_EQ(info.views.size(), static_cast<std::size_t>(std::floor(0.02 / period + 1e-9)) + 1);
  EXPECT_NEAR(info.views.front().time_s, summary.average_from, 1e-12);
  for (std::size_t k = 1; k < info.views.size(); ++k) {
    EXPECT_NEAR(info.views[k].time_s - info.views[k - 1].time_s, period, 1e-9);
  }
  EXPECT_EQ(summary.view_frames, static_cast<std::int64_t>(info.views.size()));
  std::int64_t records = 0;
  for (const SnapshotInfo& v : info.views) records += v.particles;
  EXPECT_EQ(summary.view_particles, records);
  EXPECT_NE(summary.BriefReport().find("view: " + std::to_string(info.views.size()) + " frames"),
            std::string::npos);
  const SnapshotInfo& middle = info.views[info.views.size() / 2];
  const Snapshot view = ReadSnapshot(file, middle.name, "views");
  const auto same_time = std::find_if(
      info.snapshots.begin(), info.snapshots.end(),
      [&](const SnapshotInfo& s) { return std::abs(s.time_s - middle.time_s) < 0.5 * dt; });
  ASSERT_NE(same_time, info.snapshots.end());
  const Snapshot all = ReadSnapshot(file, same_time->name);
  std::map<std::int64_t, std::size_t> in_view;
  for (std::size_t i = 0; i < view.size(); ++i) in_view[view.id[i]] = i;
  std::size_t inside = 0;
  for (std::size_t i = 0; i < all.size(); ++i) {
    const Eigen::Vector3d p(all.position[3 * i], all.position[3 * i + 1], all.position[3 * i + 2]);
    if (!scene.run.view.Contains(p)) {
      EXPECT_EQ(in_view.count(all.id[i]), 0u);
      continue;
    }
    ++inside;
    ASSERT_EQ(in_view.count(all.id[i]), 1u);
    const std::size_t j = in_view[all.id[i]];
    for (int k = 0; k < 3; ++k) {
      EXPECT_EQ(view.position[3 * j + k], all.position[3 * i + k]);
      EXPECT_EQ(view.velocity[3 * j + k], all.velocity[3 * i + k]);
    }
  }
  EXPECT_EQ(inside, view.size());
  EXPECT_GT(inside, 20u);
  EXPECT_FALSE(file.Exists("views/" + middle.name + "/omega"));
  // A box inside out is refused by name.
  EXPECT_THROW(Scene(kShortScene, {"dem.run.view.interval=0.002", "dem.run.view.box_min=[0, 0, 0]",
                                   "dem.run.view.box_max=[0.01, -0.01, 0.01]"}),
               InputError);
}

TEST(DemRun, RestartFromCheckpointContinuesBitForBit) {
  const std::string full = TempPath("full.h5"), part = TempPath("part.h5"),
                    rest = TempPath("rest.h5");
  const SceneOptions scene = Scene(
      kShortScene,
      {"dem.run.end_time=0.06", "dem.run.snapshot_interval=0", "dem.run.checkpoint_interval=0.03"});
  RunScene(scene, full);
  // The same run stopped at 0.03 s wrote the checkpoint the full run also wrote at 0.03 s.
  const SceneOptions first = Scene(
      kShortScene,
      {"dem.run.end_time=0.03", "dem.run.snapshot_interval=0", "dem.run.checkpoint_interval=0.03"});
  RunScene(first, part);
  RunScene(scene, rest, {}, "", part + ".checkpoint.h5");
  const H5File a = H5File::OpenReadOnly(full), b = H5File::OpenReadOnly(rest);
  const Snapshot last_a = ReadSnapshot(a, ReadRunInfo(a).snapshots.back().name);
  const Snapshot last_b = ReadSnapshot(b, ReadRunInfo(b).snapshots.back().name);
  EXPECT_EQ(last_a.id, last_b.id);
  EXPECT_EQ(last_a.position, last_b.position);
  EXPECT_EQ(last_a.omega, last_b.omega);
}

// A checkpoint written before a key existed (here: dem.feed.blocked) ran with the key's
// default: a restart with the default continues, one with another value is refused by name.
TEST(DemRun, RestartTakesAKeyTheCheckpointLacksAsItsDefault) {
  const std::vector<std::string> common = {"dem.run.snapshot_interval=0",
                                           "dem.run.checkpoint_interval=0.03"};
  SceneOptions first, longer, other;
  std::vector<std::string> first_set = common, longer_set = common;
  first_set.push_back("dem.run.end_time=0.03");
  longer_set.push_back("dem.run.end_time=0.04");
  std::string older = EffectiveScene(first_set, &first);
  const std::size_t at = older.find("blocked: defer\n");
  ASSERT_NE(at, std::string::npos) << older;
  older.erase(older.rfind('\n', at) + 1, older.find('\n', at) - older.rfind('\n', at));
  ASSERT_EQ(older.find("blocked"), std::string::npos) << older;
  const std::string part = TempPath("older.h5");
  RunScene(first, part, {}, older);
  const std::string checkpoint = part + ".checkpoint.h5";
  const std::string now = EffectiveScene(longer_set, &longer);
  EXPECT_NO_THROW(RunScene(longer, TempPath("newer.h5"), {}, now, checkpoint));
  longer_set.push_back("dem.feed.blocked=drop");
  const std::string dropped = EffectiveScene(longer_set, &other);
  try {
    RunScene(other, TempPath("dropped.h5"), {}, dropped, checkpoint);
    ADD_FAILURE() << "a restart with another feed rule was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("dem.feed.blocked"), std::string::npos) << e.what();
  }
}

// A restart from another rate's checkpoint is refused by name unless asked for; asked for, the
// state is taken as it is and the new rate's frame acts from the first step: the particles move
// away from where the same continuation at the checkpoint's rate takes them.
TEST(DemRun, RestartAtAnotherRateOnlyWhenAskedAndRunsAtTheNewRate) {
  const std::vector<std::string> common = {"dem.run.snapshot_interval=0",
                                           "dem.run.checkpoint_interval=0.03"};
  SceneOptions first, same, faster;
  std::vector<std::string> first_set = common, same_set = common, faster_set = common;
  first_set.push_back("dem.run.end_time=0.03");
  same_set.push_back("dem.run.end_time=0.05");
  faster_set.insert(faster_set.end(), {"dem.run.end_time=0.05", "dem.rpm=32"});
  const std::string part = TempPath("rate16.h5");
  RunScene(first, part, {}, EffectiveScene(first_set, &first));
  const std::string checkpoint = part + ".checkpoint.h5";
  const std::string same_yaml = EffectiveScene(same_set, &same);
  const std::string faster_yaml = EffectiveScene(faster_set, &faster);
  try {
    RunScene(faster, TempPath("refused.h5"), {}, faster_yaml, checkpoint);
    ADD_FAILURE() << "a restart at another rate was accepted without being asked for";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("dem.rpm = 32 differs"), std::string::npos) << e.what();
  }
  const std::string at16 = TempPath("at16.h5"), at32 = TempPath("at32.h5");
  RunScene(same, at16, {}, same_yaml, checkpoint, RestartScene::kOtherRate);
  RunScene(faster, at32, {}, faster_yaml, checkpoint, RestartScene::kOtherRate);
  const H5File a = H5File::OpenReadOnly(at16), b = H5File::OpenReadOnly(at32);
  EXPECT_DOUBLE_EQ(ReadRunInfo(b).rpm, 32);
  const Snapshot end16 = ReadSnapshot(a, ReadRunInfo(a).snapshots.back().name);
  const Snapshot end32 = ReadSnapshot(b, ReadRunInfo(b).snapshots.back().name);
  std::map<std::int64_t, std::size_t> at_16;
  for (std::size_t i = 0; i < end16.size(); ++i) at_16[end16.id[i]] = i;
  std::size_t common_ids = 0;
  double moved = 0;
  for (std::size_t j = 0; j < end32.size(); ++j) {
    const auto it = at_16.find(end32.id[j]);
    if (it == at_16.end()) continue;
    ++common_ids;
    for (int k = 0; k < 3; ++k) {
      moved =
          std::max(moved, std::abs(end16.position[3 * it->second + k] - end32.position[3 * j + k]));
    }
  }
  EXPECT_GT(common_ids, 100u);
  EXPECT_GT(moved, 1e-5);  // m: the faster table has moved them
  // Only the rate may differ: another key is still refused by name.
  faster_set.push_back("dem.feed.blocked=drop");
  SceneOptions dropped;
  const std::string dropped_yaml = EffectiveScene(faster_set, &dropped);
  try {
    RunScene(dropped, TempPath("dropped32.h5"), {}, dropped_yaml, checkpoint,
             RestartScene::kOtherRate);
    ADD_FAILURE() << "a restart at another rate with another feed rule was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("dem.feed.blocked"), std::string::npos) << e.what();
  }
}

TEST(DemLammps, ImportedBenchStateMatchesLammpsAfter1000Steps) {
  const std::string gz = std::string(CHUTELAB_SHARED_DIR) + "/dem_bench/chute_init.data.gz";
  CHUTELAB_REQUIRE(std::filesystem::exists(gz), gz);
  const std::string data = TempPath("chute_init.data");
  if (std::system(("gzip -dc '" + gz + "' > '" + data + "'").c_str()) != 0) {
    FAIL() << "gzip could not unpack " << gz;
  }
  const auto lammps = ReadLammpsData(data);
  ASSERT_EQ(lammps.size(), 14060u);
  const double R = 0.035;
  EngineOptions o;
  o.integrator = Integrator::kVelocityVerlet;
  const double th = 25 * std::numbers::pi / 180;
  o.gravity = 9.81 * Eigen::Vector3d(0, -std::cos(th), std::sin(th));
  o.box_lo = {-0.04, -0.005, 0};
  o.box_hi = {0.04, 0.075, 0.2394};
  o.periodic_z = true;
  Wall cylinder;
  cylinder.kind = Wall::Kind::kCylinder;
  cylinder.point = {0, R, 0};
  cylinder.radius = R;
  Engine engine(o, {cylinder});
  std::vector<ParticleState> particles;
  for (const auto& p : lammps) particles.push_back(ChuteFromLammps(p, R));
  engine.AddParticles(particles, false);
  auto ke_vz = [&] {
    double ke = 0, vz = 0;
    for (std::size_t i = 0; i < engine.size(); ++i) {
      ke += 0.5 * engine.mass()[i] *
            (engine.vx()[i] * engine.vx()[i] + engine.vy()[i] * engine.vy()[i] +
             engine.vz()[i] * engine.vz()[i]);
      vz += engine.vz()[i];
    }
    return std::pair{ke, vz / engine.size()};
  };
  // LAMMPS thermo of in.chute_lammps (this machine, Debian LAMMPS 20220623): step 0 and 1000.
  EXPECT_NEAR(ke_vz().first, 0.36926542, 1e-6);
  engine.Step(1000);
  const auto [ke, vz] = ke_vz();
  EXPECT_LE(std::abs(ke / 0.37205716 - 1), 0.005) << "KE " << ke;
  EXPECT_LE(std::abs(vz / 1.2046812 - 1), 0.005) << "mean v_z " << vz;
  RecordProperty("ke_rel", Sci(ke / 0.37205716 - 1));
  RecordProperty("vz_rel", Sci(vz / 1.2046812 - 1));
  std::filesystem::remove(data);
}

}  // namespace
}  // namespace chutelab::dem
