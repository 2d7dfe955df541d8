#include "chutelab/core/hdf5.h"

#include <gtest/gtest.h>
#include <hdf5.h>

#include <filesystem>
#include <fstream>

#include "chutelab/core/error.h"

namespace chutelab {
namespace {

std::string TempPath(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("chutelab_h5_" + name)).string();
}

TEST(Hdf5, TypedDatasetsRoundTripWithCompression) {
  const std::string path = TempPath("roundtrip.h5");
  std::vector<float> big(100 * 200);
  for (std::size_t i = 0; i < big.size(); ++i) big[i] = static_cast<float>(i) * 0.25f;
  {
    auto file = H5File::Create(path);
    file.Write("fields/u", big, {100, 200});
    file.Write("ids", std::vector<std::int64_t>{5, -3, 9});
    file.Write("snapshots/000001/radius", std::vector<double>{1.5e-3, 1.5e-3});
    file.Write("mask", std::vector<std::uint8_t>{1, 0, 1});
  }
  auto file = H5File::OpenReadOnly(path);
  const auto u = file.Read<float>("fields/u");
  ASSERT_EQ(u.shape, (std::vector<std::uint64_t>{100, 200}));
  EXPECT_EQ(u.data, big);
  EXPECT_EQ(file.Read<std::int64_t>("ids").data, (std::vector<std::int64_t>{5, -3, 9}));
  EXPECT_EQ(file.Read<double>("snapshots/000001/radius").data.size(), 2u);
  EXPECT_TRUE(file.Exists("snapshots/000001"));
  EXPECT_FALSE(file.Exists("snapshots/000002/radius"));
  EXPECT_EQ(file.List("snapshots"), (std::vector<std::string>{"000001"}));
  EXPECT_EQ(file.Shape("fields/u"), (std::vector<std::uint64_t>{100, 200}));
  std::filesystem::remove(path);
}

TEST(Hdf5, MissingDatasetAndWrongTypeAreNamed) {
  const std::string path = TempPath("missing.h5");
  { H5File::Create(path).Write("a", std::vector<double>{1, 2}); }
  auto file = H5File::OpenReadOnly(path);
  try {
    file.Read<double>("tracks/X");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("missing dataset 'tracks/X'"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos);
  }
  EXPECT_THROW(file.Read<std::int32_t>("a"), InputError);
  std::filesystem::remove(path);
}

TEST(Hdf5, AttributesAndProvenance) {
  const std::string path = TempPath("attrs.h5");
  {
    auto file = H5File::Create(path);
    file.Write("u", std::vector<float>{1, 2, 3});
    file.SetAttribute("/", "dt", 2.5e-3);
    file.SetAttribute("/", "pairs", std::int64_t{12});
    file.SetAttribute("u", "units", "px");
    WriteProvenance(file, {"piv_field",
                           "piv:\n  dt_s: 0.0025\n",
                           {"a.png", "b.png", "two\nlines.png", "a b\\c.png"}});
  }
  auto file = H5File::OpenReadOnly(path);
  EXPECT_DOUBLE_EQ(file.GetDoubleAttribute("/", "dt"), 2.5e-3);
  EXPECT_EQ(file.GetIntAttribute("/", "pairs"), 12);
  EXPECT_EQ(file.GetStringAttribute("u", "units"), "px");
  EXPECT_EQ(file.GetStringAttribute("/", "kind"), "piv_field");
  // One line per input (issue 31 row 17): a newline or backslash in a name is escaped.
  EXPECT_EQ(file.GetStringAttribute("/", "inputs"),
            "a.png\nb.png\ntwo\\nlines.png\na b\\\\c.png\n");
  EXPECT_FALSE(file.HasAttribute("/", "nope"));
  EXPECT_THROW(file.GetDoubleAttribute("/", "nope"), InputError);
  const std::string text = DescribeH5(path);
  EXPECT_NE(text.find("kind: piv_field"), std::string::npos) << text;
  EXPECT_NE(text.find("u  float32 [3]"), std::string::npos) << text;
  EXPECT_NE(text.find("dt = 0.0025"), std::string::npos) << text;
  EXPECT_NE(text.find("dt_s: 0.0025"), std::string::npos) << text;
  std::filesystem::remove(path);
}

TEST(Hdf5, DimensionScalesAttach) {
  const std::string path = TempPath("scales.h5");
  auto file = H5File::Create(path);
  file.Write("x", std::vector<double>{1, 2, 3});
  file.Write("y", std::vector<double>{1, 2});
  file.Write("u", std::vector<float>(6), {2, 3});
  EXPECT_NO_THROW(file.AttachScale("u", 0, "y"));
  EXPECT_NO_THROW(file.AttachScale("u", 1, "x"));
  EXPECT_THROW(file.AttachScale("u", 1, "nothere"), InputError);
  std::filesystem::remove(path);
}

// Issue 31, item 14: an external link inside a product (to a dataset or a group of another
// file) is refused by name, never followed to a file the user did not give.
TEST(Hdf5, ExternalLinksAreRefusedNotFollowed) {
  const std::string other = TempPath("other.h5"), product = TempPath("linked.h5");
  {
    auto file = H5File::Create(other);
    file.Write("fields/x", std::vector<double>{1, 2, 3});
    file.SetAttribute("fields/x", "units", "px");
  }
  {
    auto file = H5File::Create(product);
    file.Write("own", std::vector<double>{4});
  }
  const hid_t raw = H5Fopen(product.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  ASSERT_GE(raw, 0);
  ASSERT_GE(H5Lcreate_external(other.c_str(), "/fields/x", raw, "x", H5P_DEFAULT, H5P_DEFAULT), 0);
  ASSERT_GE(H5Lcreate_external(other.c_str(), "/fields", raw, "fields", H5P_DEFAULT, H5P_DEFAULT),
            0);
  H5Fclose(raw);
  const auto file = H5File::OpenReadOnly(product);
  EXPECT_EQ(file.Read<double>("own").data, std::vector<double>{4});
  for (const char* name : {"x", "fields/x"}) {
    try {
      file.Read<double>(name);
      ADD_FAILURE() << name << " was read through an external link";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("is an external link"), std::string::npos) << e.what();
    }
  }
  // Nor their attributes, nor a listing of the file that would leave them out (issue 31 row 14:
  // chutelab.open() dropped them silently).
  EXPECT_THROW(file.GetStringAttribute("fields/x", "units"), InputError);
  EXPECT_THROW(file.HasAttribute("fields/x", "units"), InputError);
  try {
    file.Objects();
    ADD_FAILURE() << "the file was listed without its external links";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("is an external link"), std::string::npos) << e.what();
  }
  std::filesystem::remove(other);
  std::filesystem::remove(product);
}

TEST(Hdf5, NotHdf5OrMissingFileIsInputError) {
  EXPECT_THROW(H5File::OpenReadOnly(TempPath("does_not_exist.h5")), InputError);
  const std::string path = TempPath("text.h5");
  std::ofstream(path) << "hello";
  EXPECT_THROW(H5File::OpenReadOnly(path), InputError);
  EXPECT_THROW(H5File::Create("/nonexistent_dir/x.h5"), IoError);
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace chutelab
