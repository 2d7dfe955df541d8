// Column coarse-graining (core/columns.h): exact slice volumes, and spheres far outside.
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

}  // namespace
}  // namespace chutelab
