// dem.run.tracer_interval: the DEM writes tracer states at the PTV cameras' frame rate (for
// `chutelab render dem`), independently of the field sampling interval.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <map>

#include "chutelab/core/config.h"
#include "chutelab/core/error.h"
#include "chutelab/core/hdf5.h"
#include "chutelab/dem/run_file.h"
#include "chutelab/dem/scene.h"

namespace chutelab::dem {
namespace {

const char* kShortScene = R"(
dem:
  rpm: 16
  chute: {z_start: -0.05, z_outlet: 0.03}
  stiffness: {max_overlap: 0.02, impact_speed: 2.0, steps_per_contact: 20}
  feed: {mass_rate: 0.2, x_min: -0.01, x_max: 0.01, y_min: 0.002, y_max: 0.012, z: -0.045,
         velocity: [0, 0, 1.0], tracer_fraction: 0.2}
  run: {end_time: 0.03, average_time: 0.01, sample_interval: 0.002, tracer_interval: 0.0005,
        snapshot_interval: 0}
  fields: {nx: 28, ny: 20, nz: 20}
)";

TEST(DemTracerRate, TracersAreWrittenEveryTracerInterval) {
  Config config = Config::FromString(kShortScene, "scene.yaml");
  const SceneOptions scene = SceneOptions::FromConfig(config.Root().Child("dem"));
  config.CheckUnknownKeys();
  EXPECT_DOUBLE_EQ(scene.run.tracer_interval, 5e-4);
  const std::string path =
      (std::filesystem::temp_directory_path() / "chutelab_lab_tracer_rate.h5").string();
  RunScene(scene, path);
  const H5File file = H5File::OpenReadOnly(path);
  const RunTracers tracers = ReadRunTracers(file);
  const auto& frame = tracers.frame;
  const auto& time = tracers.time_s;
  ASSERT_FALSE(frame.empty());
  std::map<std::int64_t, double> frame_time;
  for (std::size_t i = 0; i < frame.size(); ++i) {
    const auto [it, inserted] = frame_time.emplace(frame[i], time[i]);
    if (!inserted) {
      EXPECT_EQ(it->second, time[i]);  // one time per frame
    }
  }
  // Consecutive frames 0.5 ms apart (to the step dt, ~5 us) up to the end time.
  const double dt = file.GetDoubleAttribute("/", "dt");
  std::int64_t previous = -1;
  double previous_time = 0;
  for (const auto& [f, t] : frame_time) {
    if (previous >= 0) {
      EXPECT_EQ(f, previous + 1);
      EXPECT_NEAR(t - previous_time, 5e-4, dt);
    }
    previous = f;
    previous_time = t;
  }
  // Frame f is taken at t = f * 0.5 ms (frames before the first tracer is fed are empty), up to
  // the end time.
  for (const auto& [f, t] : frame_time) EXPECT_NEAR(t, f * 5e-4, f * dt + dt) << "frame " << f;
  EXPECT_NEAR(frame_time.rbegin()->second, 0.03, 5e-4 + dt);
  EXPECT_GE(frame_time.size(), 40u);
  std::filesystem::remove(path);
}

TEST(DemTracerRate, RejectsANegativeInterval) {
  Config config = Config::FromString("dem:\n  run: {tracer_interval: -1}\n", "scene.yaml");
  EXPECT_THROW(SceneOptions::FromConfig(config.Root().Child("dem")), InputError);
}

}  // namespace
}  // namespace chutelab::dem
