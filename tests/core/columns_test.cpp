// Column coarse-graining (core/columns.h): exact slice volumes, spheres far outside, the band.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <numbers>
#include <vector>

#include "chutelab/core/columns.h"

namespace chutelab {
namespace {

TEST(Columns, SliceVolumesOfASphereSumToItsVolume) {
  std::vector<double> column(10, 0.0);
  const double r = 1.5e-3;
  AddSphereSlices(4.2e-3, r, 0, 1e-3, 10, column.data(), 1);
  double sum = 0;
  for (double v : column) sum += v;
  EXPECT_NEAR(sum, 4 * std::numbers::pi / 3 * r * r * r, 1e-18);
  EXPECT_EQ(column[0], 0);
  EXPECT_GT(column[2], 0);  // 2.7 mm to 3 mm: a cap
  EXPECT_EQ(column[6], 0);
}

TEST(Columns, SpheresFarOutsideTheColumnAddNothing) {
  // fuzz_products: a snapshot at y = 1e300 m made the slice index overflow int.
  for (double y : {1e300, -1e300, std::numeric_limits<double>::quiet_NaN(), 0.02, -0.01}) {
    std::vector<double> column(10, 0.0);
    AddSphereSlices(y, 1.5e-3, 0, 1e-3, 10, column.data(), 1);
    for (double v : column) EXPECT_EQ(v, 0) << "y = " << y;
  }
}

TEST(Columns, BandColumnsAreThoseWhoseCentresLieInTheBandElseTheNearest) {
  // The paper's 0.5 cm centreline band on 2.5 mm columns: the two centres at +-1.25 mm, not
  // the neighbours at +-3.75 mm whose cells only overlap it.
  std::vector<double> x;
  for (int k = 0; k < 28; ++k) x.push_back(-0.035 + (k + 0.5) * 0.0025);
  EXPECT_EQ(BandColumns(x, 0.0, 0.005), (std::vector<std::size_t>{13, 14}));
  EXPECT_EQ(BandColumns(x, 0.0, 0.01), (std::vector<std::size_t>{12, 13, 14, 15}));
  // A band narrower than a column, between two centres: both nearest; beside one: that one.
  EXPECT_EQ(BandColumns(x, 0.0, 0.001), (std::vector<std::size_t>{13, 14}));
  EXPECT_EQ(BandColumns(x, 0.001, 0.001), (std::vector<std::size_t>{14}));
  EXPECT_TRUE(BandColumns({}, 0.0, 0.005).empty());
}

}  // namespace
}  // namespace chutelab
