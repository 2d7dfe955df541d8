// The path real reports take: a small DEM run written by dem::RunScene, read by the comparison.
// The fixture products of test_products.h write no standard errors; a real run does.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>

#include "chutelab/compare/compare.h"
#include "chutelab/core/config.h"
#include "chutelab/core/hdf5.h"
#include "chutelab/dem/scene.h"
#include "test_products.h"

namespace chutelab::compare {
namespace {

// A 13 cm chute fed for 0.15 s, averaged over the last 0.05 s (25 samples).
const char* kScene = R"(
dem:
  rpm: 16
  chute: {z_start: -0.05, z_outlet: 0.08}
  stiffness: {max_overlap: 0.02, impact_speed: 2.0, steps_per_contact: 20}
  feed: {mass_rate: 0.3, x_min: -0.012, x_max: 0.012, y_min: 0.002, y_max: 0.014, z: -0.045,
         velocity: [0, 0, 1.0]}
  run: {end_time: 0.15, average_time: 0.05, sample_interval: 0.002, snapshot_interval: 0}
  fields: {nx: 28, ny: 20, nz: 26}
)";

// Regression: compare read fields/bed_height_std, which the DEM did not write, so the DEM's
// bed-height standard error was 0 in every real report.
TEST(CompareDemRun, RealRunGivesNonZeroStandardErrors) {
  const auto dir = std::filesystem::temp_directory_path() / "chutelab_compare_dem_run";
  std::filesystem::remove_all(dir);
  RunInputs run = testing::WriteRate(dir.string(), 16);
  run.dem = (dir / "real_dem.h5").string();
  Config config = Config::FromString(kScene, "scene.yaml");
  const dem::SceneOptions scene = dem::SceneOptions::FromConfig(config.Root().Child("dem"));
  dem::RunScene(scene, run.dem, {}, config.EffectiveYaml());

  const H5File file = H5File::OpenReadOnly(run.dem);
  const auto bed_std = file.Read<double>("fields/bed_height_std").data;
  EXPECT_GT(*std::max_element(bed_std.begin(), bed_std.end()), 0);

  CompareOptions o = testing::Options({run});
  o.stations_m = {0.02, 0.05};
  o.auto_shift = false;
  const CompareResult r = Compare(o);
  ASSERT_EQ(r.rates.size(), 1u);
  const RateResult& rate = r.rates[0];
  EXPECT_NE(rate.dem_uncertainty.find("fields/bed_height_std"), std::string::npos)
      << rate.dem_uncertainty;
  ASSERT_FALSE(rate.bed.dem_se.empty());
  EXPECT_GT(*std::max_element(rate.bed.dem_se.begin(), rate.bed.dem_se.end()), 0);
  for (double se : rate.bed.dem_se) EXPECT_LT(se, 3e-3);  // m: a fraction of a diameter
  const Series& streamwise = rate.stations[0].streamwise;
  ASSERT_FALSE(streamwise.dem_se.empty());
  EXPECT_GT(*std::max_element(streamwise.dem_se.begin(), streamwise.dem_se.end()), 0);
}

}  // namespace
}  // namespace chutelab::compare
