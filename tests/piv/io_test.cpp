#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "chutelab/core/config.h"
#include "chutelab/core/error.h"
#include "chutelab/core/hdf5.h"
#include "chutelab/core/text_table.h"
#include "chutelab/piv/average.h"
#include "chutelab/piv/io.h"
#include "chutelab/piv/options.h"
#include "chutelab/piv/sequence.h"
#include "chutelab/synth/particle_images.h"
#include "piv_test_util.h"

namespace chutelab::piv {
namespace {

namespace fs = std::filesystem;

PivField SmallField(float u0) {
  PivField f;
  f.nx = 3;
  f.ny = 2;
  f.window = f.step = 16;
  f.x = {7.5, 23.5, 39.5};
  f.y = {7.5, 23.5};
  for (int k = 0; k < 6; ++k) {
    f.u.push_back(u0 + k);
    f.v.push_back(-0.5f * k);
    f.peak_ratio.push_back(2.0f);
    f.flag.push_back(k == 5 ? kInvalid : k == 4 ? kReplaced : kValid);
  }
  return f;
}

class PivIoTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("chutelab_piv_io_" +
            std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }
  fs::path dir_;
};

TEST_F(PivIoTest, HdfLayoutFollowsTheDesignContract) {
  PivProduct product;
  product.pairs = {SmallField(1.0f), SmallField(3.0f)};
  product.pair_names = {"a0 b0", "a1 b1"};
  FieldAccumulator accumulator;
  for (const auto& f : product.pairs) accumulator.Add(f);
  product.average = accumulator.Result();
  product.units = {2000.0, 0.001};
  WritePivH5(Path("f.h5"), product, {"piv_field", "piv: {}\n", {"a0", "b0"}});
  const H5File file = H5File::OpenReadOnly(Path("f.h5"));
  EXPECT_EQ(file.Shape("u"), (std::vector<std::uint64_t>{2, 2, 3}));
  EXPECT_EQ(file.Shape("flag"), (std::vector<std::uint64_t>{2, 2, 3}));
  EXPECT_EQ(file.Shape("mean/u"), (std::vector<std::uint64_t>{2, 3}));
  EXPECT_EQ(file.Read<double>("x").data, (std::vector<double>{7.5, 23.5, 39.5}));
  EXPECT_EQ(file.Read<float>("u").data[6], 3.0f);
  EXPECT_EQ(file.Read<std::uint8_t>("flag").data[5], kInvalid);
  EXPECT_FLOAT_EQ(file.Read<float>("mean/u").data[0], 2.0f);
  EXPECT_FLOAT_EQ(file.Read<float>("std/u").data[0], std::sqrt(2.0f));
  EXPECT_EQ(file.Read<std::int32_t>("count").data, (std::vector<std::int32_t>{2, 2, 2, 2, 0, 0}));
  EXPECT_DOUBLE_EQ(file.GetDoubleAttribute("/", "dt"), 0.001);
  EXPECT_DOUBLE_EQ(file.GetDoubleAttribute("/", "px_per_m"), 2000.0);
  EXPECT_EQ(file.GetStringAttribute("/", "kind"), "piv_field");
  // 1 px per pair = 1 / (2000 px/m * 0.001 s) = 0.5 m/s.
  EXPECT_FLOAT_EQ(file.Read<float>("velocity/u").data[0], 0.5f);
}

TEST_F(PivIoTest, CsvHasTheContractColumnsAndUnits) {
  const PivField field = SmallField(1.0f);
  WriteFieldCsv(Path("f.csv"), field, {});
  const NumericTable px = ReadNumericTable(Path("f.csv"), 5);
  EXPECT_EQ(px.header, (std::vector<std::string>{"x", "y", "u", "v", "flag"}));
  ASSERT_EQ(px.rows.size(), 6u);
  EXPECT_EQ(px.rows[4], (std::vector<double>{23.5, 23.5, 5.0, -2.0, 1.0}));
  WriteFieldCsv(Path("m.csv"), field, {2000.0, 0.001});
  EXPECT_DOUBLE_EQ(ReadNumericTable(Path("m.csv"), 5).rows[4][2], 2.5);
}

TEST_F(PivIoTest, OpenPivTextRightHandedFlipsYAndV) {
  const PivField field = SmallField(1.0f);
  WriteOpenPivText(Path("o.txt"), field, 64, OpenPivCoordinates::kRightHanded, {});
  const NumericTable t = ReadNumericTable(Path("o.txt"), 6);
  ASSERT_EQ(t.rows.size(), 6u);
  EXPECT_DOUBLE_EQ(t.rows[3][1], 63 - 23.5);
  EXPECT_DOUBLE_EQ(t.rows[3][3], 1.5);
  EXPECT_EQ(t.rows[4][4], 1);  // replaced -> openpiv flag 1
  EXPECT_EQ(t.rows[5][5], 1);  // invalid -> mask 1
  EXPECT_EQ(t.rows[0][4], 0);
}

TEST(PivOptionsTest, ConfigReadsPassesAndNamesBadFields) {
  Config config = Config::FromString(
      "piv:\n  passes:\n    - {window: 64}\n    - {window: 32, overlap: 0.75}\n"
      "    - {window: 16, iterations: 3}\n  interpolation: bspline3\n",
      "run.yaml");
  PivOptions options;
  ReadPivOptions(config.Root().Child("piv"), &options);
  config.CheckUnknownKeys();
  ASSERT_EQ(options.passes.size(), 3u);
  EXPECT_EQ(options.passes[0].window, 64);
  EXPECT_EQ(options.passes[1].overlap, 0.75);
  EXPECT_EQ(options.passes[2].iterations, 3);
  EXPECT_EQ(options.interpolation, Interpolation::kBspline3);

  Config bad =
      Config::FromString("piv:\n  passes:\n    - {window: 32}\n    - {window: 4}\n", "bad.yaml");
  PivOptions b;
  try {
    ReadPivOptions(bad.Root().Child("piv"), &b);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.yaml: piv.passes[1].window = 4"), std::string::npos)
        << e.what();
  }
  Config typo = Config::FromString("piv:\n  subpixle: gaussian\n", "typo.yaml");
  PivOptions t;
  ReadPivOptions(typo.Root().Child("piv"), &t);
  EXPECT_THROW(typo.CheckUnknownKeys(), InputError);
}

TEST(SequenceTest, AbAndSlidingPairsWithARange) {
  using P = std::vector<std::pair<std::size_t, std::size_t>>;
  EXPECT_EQ(MakePairs(6, Pairing::kAb), (P{{0, 1}, {2, 3}, {4, 5}}));
  EXPECT_EQ(MakePairs(4, Pairing::kSliding), (P{{0, 1}, {1, 2}, {2, 3}}));
  EXPECT_EQ(MakePairs(10, Pairing::kAb, 3, 7), (P{{3, 4}, {5, 6}}));
  EXPECT_THROW(MakePairs(1, Pairing::kAb), InputError);
  EXPECT_THROW(MakePairs(5, Pairing::kAb, 4, 9), InputError);
}

TEST(AverageTest, OnlyValidSamplesCount) {
  FieldAccumulator accumulator;
  accumulator.Add(SmallField(1.0f));
  accumulator.Add(SmallField(2.0f));
  accumulator.Add(SmallField(6.0f));
  const FieldAverage avg = accumulator.Result();
  EXPECT_FLOAT_EQ(avg.mean_u[1], 4.0f);  // (2 + 3 + 7) / 3
  EXPECT_FLOAT_EQ(avg.std_u[1], std::sqrt(7.0f));
  EXPECT_EQ(avg.count[4], 0);  // replaced in every field
  FieldAccumulator with_replaced(true);
  with_replaced.Add(SmallField(1.0f));
  EXPECT_EQ(with_replaced.Result().count[4], 1);
  PivField other = SmallField(0.0f);
  other.nx = 2;
  EXPECT_THROW(accumulator.Add(other), InputError);
}

TEST(EnsembleTest, SparsePairsAveragedBeforeThePeakFit) {
  // 0.01 ppp: about 2.5 particles per 16 px window, too few for one pair; the ensemble of 8
  // pairs recovers the shift.
  synth::ParticleImageOptions image;
  image.density_ppp = 0.01;
  const auto flow = synth::AnalyticFlow::Uniform(1.25, -0.4);
  std::vector<synth::ImagePair> pairs;
  for (int k = 0; k < 8; ++k) {
    image.seed = 50 + k;
    pairs.push_back(synth::RenderParticlePair(image, flow));
  }
  const PairLoader load = [&](std::size_t k, cv::Mat* a, cv::Mat* b) {
    *a = pairs[k].a;
    *b = pairs[k].b;
  };
  const PivField ensemble = ProcessEnsemble(pairs.size(), load, PivOptions{});
  const PivField single = ProcessPair(pairs[0].a, pairs[0].b, PivOptions{});
  const auto e = testing::ErrorAgainst(ensemble, flow, 256, 256, 16);
  const auto s = testing::ErrorAgainst(single, flow, 256, 256, 16);
  EXPECT_LE(e.rms, 0.05);
  EXPECT_LT(e.rms, 0.5 * s.rms);
}

}  // namespace
}  // namespace chutelab::piv
