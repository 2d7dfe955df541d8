// geometry.yaml: what the writer writes the reader reads back, and the older key is still read.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "chutelab/core/error.h"
#include "chutelab/synth/piv_geometry.h"

namespace chutelab::synth {
namespace {

std::string TempPath(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("chutelab_geometry_" + name)).string();
}

TEST(PivGeometry, WrittenFileReadsBack) {
  PivGeometry g;
  g.px_per_m = 2215.28241;
  g.dt_s = 0.002;
  g.surface_y_m = 0.0068986274;
  g.image_size = {640, 160};
  g.z_from_px = {0.00045140971482, 0, -0.144225403885};
  g.x_from_px = {0, -0.00045140971482, 0.0358870723282};
  g.snapshot_times_s = {0.36, 0.364};
  g.path_rms_max_px = std::array<double, 2>{0.07, 0.6};
  const std::string path = TempPath("round_trip.yaml");
  WritePivGeometry(g, path);
  const PivGeometry back = ReadPivGeometry(path);
  EXPECT_EQ(back.z_from_px, g.z_from_px);
  EXPECT_EQ(back.x_from_px, g.x_from_px);
  EXPECT_EQ(back.px_per_m, g.px_per_m);
  EXPECT_EQ(back.dt_s, g.dt_s);
  EXPECT_EQ(back.rpm, -1);
}

TEST(PivGeometry, OlderKeyImageToChuteIsRead) {
  const std::string path = TempPath("old_key.yaml");
  std::ofstream(path) << "px_per_m: 6400\nimage_to_chute:\n  z: [1, 0, 0.5]\n  x: [0, 2, -1]\n";
  const PivGeometry g = ReadPivGeometry(path);
  EXPECT_EQ(g.z_from_px, (std::array<double, 3>{1, 0, 0.5}));
  EXPECT_EQ(g.x_from_px, (std::array<double, 3>{0, 2, -1}));
  std::ofstream(path) << "px_per_m: 6400\n";
  EXPECT_THROW(ReadPivGeometry(path), InputError);
}

}  // namespace
}  // namespace chutelab::synth
