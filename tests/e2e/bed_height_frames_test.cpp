// Bed height in the chute frame from plate-frame tracks (bedheight.chute_from_world): the PTV
// cameras are calibrated on the dot plate, so their tracks come in the plate frame (X = chute x,
// Y = -chute z, Z = chute y); the option maps them back before binning.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <utility>

#include "chutelab/core/config.h"
#include "chutelab/core/error.h"
#include "chutelab/core/frames.h"
#include "chutelab/core/text_table.h"
#include "chutelab/dem/scene.h"
#include "chutelab/ptv/bed_height.h"
#include "chutelab/synth/recordings.h"
#include "chutelab/synth/tracers.h"

namespace chutelab::ptv {
namespace {

BedHeightOptions Read(const std::string& yaml) {
  Config config = Config::FromString(yaml);
  BedHeightOptions options;
  ReadBedHeightOptions(config.Root().Child("bedheight"), &options);
  return options;
}

const char* kGrid =
    "  z_range_m: [-0.03, 0.03]\n  z_cells: 12\n  y_range_m: [0, 0.03]\n  y_cells: 20\n";

TEST(BedHeightFrames, PlateFrameTracksWithChuteFromWorldGiveTheChuteFrameBedHeight) {
  synth::ChuteStreamOptions flow;
  flow.surface_height_m = 0.012;
  flow.shear_exponent = 6;
  synth::TracerSetOptions set;
  set.box_min = {-0.035, 0.0, -0.04};
  set.box_max = {0.035, 0.03, 0.04};
  set.dt_s = 1.0 / 200;
  set.frames = 200;
  set.tracers = 1500;
  set.seed = 3;
  const auto tracks = synth::GenerateChuteTracers(flow, set);
  TrackDensity chute(Read(std::string("bedheight:\n") + kGrid));
  TrackDensity plate(
      Read(std::string("bedheight:\n") + kGrid + "  world_to_chute: {x: X, y: Z, z: -Y}\n"));
  for (const auto& track : tracks) {
    chute.AddTrack(track.positions);
    std::vector<Eigen::Vector3d> in_plate;
    for (const auto& p : track.positions) in_plate.push_back(PlateFromChute(p));
    plate.AddTrack(in_plate);
  }
  const BedHeightMap a = chute.Compute(), b = plate.Compute();
  ASSERT_EQ(a.density, b.density);
  int valid = 0;
  for (std::size_t i = 0; i < a.profile.size(); ++i) {
    ASSERT_EQ(a.profile_valid[i], b.profile_valid[i]);
    if (!a.profile_valid[i]) continue;
    ++valid;
    EXPECT_EQ(a.profile[i], b.profile[i]);
    // And the height is the stream's surface within one cell height (1.5 mm).
    EXPECT_NEAR(b.profile[i], flow.Surface(b.z[i]), 1.5e-3) << "z = " << b.z[i];
  }
  EXPECT_GE(valid, 10);
}

TEST(BedHeightFrames, OffsetIsAddedInTheChuteFrame) {
  const BedHeightOptions o =
      Read("bedheight:\n  chute_from_world: {x: X, y: Z, z: -Y, offset_m: [0.001, 0.002, 0.5]}\n");
  const Eigen::Vector3d chute = o.chute_from_world.Apply({0.01, 0.02, 0.03});
  EXPECT_DOUBLE_EQ(chute.x(), 0.011);
  EXPECT_DOUBLE_EQ(chute.y(), 0.032);
  EXPECT_DOUBLE_EQ(chute.z(), 0.48);
}

// `render dem` with render_dem.ptv.plate_z_m places the plate (and the cameras) at that station:
// the same tracers, their plate Y moved by -plate_z_m, and the offset that maps them back.
TEST(BedHeightFrames, RenderDemPlatesAtAStationShiftOnlyPlateY) {
  Config scene_config = Config::FromString(R"(
dem:
  chute: {z_start: -0.05, z_outlet: 0.03}
  stiffness: {max_overlap: 0.02, impact_speed: 2.0, steps_per_contact: 20}
  feed: {mass_rate: 0.2, x_min: -0.01, x_max: 0.01, y_min: 0.002, y_max: 0.012, z: -0.045,
         velocity: [0, 0, 1.0], tracer_fraction: 0.2}
  run: {end_time: 0.03, average_time: 0.01, tracer_interval: 0.0005, snapshot_interval: 0}
  fields: {nx: 28, ny: 20, nz: 20}
)");
  const auto tmp = std::filesystem::temp_directory_path() / "chutelab_plate_station";
  std::filesystem::create_directories(tmp);
  const std::string run = (tmp / "run.h5").string();
  dem::RunScene(dem::SceneOptions::FromConfig(scene_config.Root().Child("dem")), run);
  std::map<std::pair<int, int>, std::vector<double>> seen[2];
  const double station[2] = {0, 0.01};
  for (int k = 0; k < 2; ++k) {
    Config render = Config::FromString(
        "render_dem:\n  piv: {enabled: false}\n  ptv: {rig: " + std::string(CHUTELAB_SOURCE_DIR) +
        "/data_samples/rigs/ptv_rig.yaml, frames: 20, plate_z_m: " + std::to_string(station[k]) +
        "}\n");
    const std::string out = (tmp / ("out" + std::to_string(k))).string();
    synth::RecordDem(synth::DemRecordingOptions::FromConfig(render.Root().Child("render_dem")), run,
                     out);
    for (const auto& row : ReadNumericTable(out + "/ptv/truth_tracks.csv", 5).rows) {
      seen[k][{static_cast<int>(row[0]), static_cast<int>(row[1])}] = {row[2], row[3], row[4]};
    }
    std::ifstream sequence(out + "/ptv/sequence.yaml");
    std::stringstream text;
    text << sequence.rdbuf();
    EXPECT_NE(text.str().find(k == 0 ? "plate_z_m: 0\n" : "plate_z_m: 0.01\n"), std::string::npos)
        << text.str();
  }
  int common = 0;
  for (const auto& [key, a] : seen[0]) {
    const auto b = seen[1].find(key);
    if (b == seen[1].end()) continue;
    ++common;
    EXPECT_EQ(b->second[0], a[0]);
    EXPECT_NEAR(b->second[1], a[1] + 0.01, 1e-12);
    EXPECT_EQ(b->second[2], a[2]);
  }
  EXPECT_GE(common, 20);
  const BedHeightOptions back =
      Read("bedheight:\n  chute_from_world: {x: X, y: Z, z: -Y, offset_m: [0, 0, 0.01]}\n");
  const Eigen::Vector3d chute = back.chute_from_world.Apply({0, -0.005, 0.01});
  EXPECT_NEAR(chute.z(), 0.015, 1e-15);
}

TEST(BedHeightFrames, RejectsAxesThatAreNotAPermutation) {
  EXPECT_THROW(Read("bedheight:\n  world_to_chute: {x: X, y: X, z: -Y}\n"), InputError);
  EXPECT_THROW(Read("bedheight:\n  world_to_chute: {x: Q}\n"), InputError);
}

}  // namespace
}  // namespace chutelab::ptv
