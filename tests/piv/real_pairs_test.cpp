// Real image pairs from OpenPIV's sample data, against openpiv-python 0.25.4 windef with the
// paper's scheme (CHUTELAB_SHARED_DIR/piv_ref). There is no truth for real images: these bound
// the agreement with the reference. Both grids hold windows [16 i, 16 i + 16); openpiv labels
// their centres 16 i + 8, we 16 i + 7.5 (the true centre in pixel-centre coordinates), so nodes
// are matched by index.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "chutelab/core/image.h"
#include "chutelab/core/text_table.h"
#include "chutelab/piv/piv.h"
#include "require.h"

namespace chutelab::piv {
namespace {

struct Agreement {
  double median = 0, p95 = 0;              // |difference| over all nodes, px
  double median_valid = 0, p95_valid = 0;  // over nodes valid in both
  double replaced = 0, reference_replaced = 0;
};

double Quantile(std::vector<double> values, double q) {
  std::sort(values.begin(), values.end());
  return values[static_cast<std::size_t>(q * (values.size() - 1))];
}

Agreement Compare(const std::string& folder, const std::string& a, const std::string& b,
                  const std::string& reference) {
  const std::string dir = std::string(CHUTELAB_SHARED_DIR) + "/piv_ref/" + folder + "/";
  const PivField field = ProcessPair(ReadImage(dir + a), ReadImage(dir + b), PivOptions{});
  const NumericTable ref = ReadNumericTable(dir + reference, 6);
  EXPECT_EQ(ref.rows.size(), field.size());
  Agreement agreement;
  std::vector<double> all, valid;
  int replaced = 0, ref_replaced = 0;
  for (std::size_t k = 0; k < std::min(ref.rows.size(), field.size()); ++k) {
    const auto& r = ref.rows[k];
    EXPECT_NEAR(r[0], field.x[k % field.nx] + 0.5, 1e-9);
    const double d = std::hypot(r[2] - field.u[k], r[3] - field.v[k]);
    all.push_back(d);
    if (field.flag[k] == kValid && r[4] == 0) valid.push_back(d);
    replaced += field.flag[k] != kValid;
    ref_replaced += r[4] != 0;
  }
  agreement.median = Quantile(all, 0.5);
  agreement.p95 = Quantile(all, 0.95);
  agreement.median_valid = Quantile(valid, 0.5);
  agreement.p95_valid = Quantile(valid, 0.95);
  agreement.replaced = static_cast<double>(replaced) / all.size();
  agreement.reference_replaced = static_cast<double>(ref_replaced) / all.size();
  return agreement;
}

bool HaveReference() {
  return std::filesystem::exists(std::string(CHUTELAB_SHARED_DIR) + "/piv_ref/openpiv_test1");
}

void Record(const Agreement& a) {
  ::testing::Test::RecordProperty("median_px", std::to_string(a.median));
  ::testing::Test::RecordProperty("p95_px", std::to_string(a.p95));
  ::testing::Test::RecordProperty("median_valid_px", std::to_string(a.median_valid));
  ::testing::Test::RecordProperty("p95_valid_px", std::to_string(a.p95_valid));
  ::testing::Test::RecordProperty("replaced", std::to_string(a.replaced));
  std::printf(
      "median %.4f p95 %.4f | both valid: median %.4f p95 %.4f | replaced %.4f (ref %.4f)\n",
      a.median, a.p95, a.median_valid, a.p95_valid, a.replaced, a.reference_replaced);
}

TEST(RealPairsTest, OpenPivTest1AgreesWithReference) {
  CHUTELAB_REQUIRE(HaveReference(), CHUTELAB_SHARED_DIR "/piv_ref");
  const Agreement a = Compare("openpiv_test1", "exp1_001_a.bmp", "exp1_001_b.bmp",
                              "openpiv_windef_test1_32-50_16-0_imagecoords.csv");
  Record(a);
  EXPECT_LE(a.median, 0.1);
  EXPECT_LE(a.median_valid, 0.1);
  EXPECT_LE(a.p95_valid, 0.4);
}

TEST(RealPairsTest, OpenPivTest2AgreesWithReference) {
  CHUTELAB_REQUIRE(HaveReference(), CHUTELAB_SHARED_DIR "/piv_ref");
  const Agreement a = Compare("openpiv_test2", "2image_00.tif", "2image_01.tif",
                              "openpiv_windef_test2_32-50_16-0_imagecoords.csv");
  Record(a);
  EXPECT_LE(a.median, 0.15);
  EXPECT_LE(a.median_valid, 0.15);
  EXPECT_LE(a.p95_valid, 0.75);
}

}  // namespace
}  // namespace chutelab::piv
