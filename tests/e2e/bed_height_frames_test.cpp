// Bed height in the chute frame from plate-frame tracks (bedheight.chute_from_world): the PTV
// cameras are calibrated on the dot plate, so their tracks come in the plate frame (X = chute x,
// Y = -chute z, Z = chute y); the option maps them back before binning.
#include <gtest/gtest.h>

#include <cmath>

#include "chutelab/core/config.h"
#include "chutelab/core/error.h"
#include "chutelab/core/frames.h"
#include "chutelab/ptv/bed_height.h"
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

TEST(BedHeightFrames, RejectsAxesThatAreNotAPermutation) {
  EXPECT_THROW(Read("bedheight:\n  world_to_chute: {x: X, y: X, z: -Y}\n"), InputError);
  EXPECT_THROW(Read("bedheight:\n  world_to_chute: {x: Q}\n"), InputError);
}

}  // namespace
}  // namespace chutelab::ptv
