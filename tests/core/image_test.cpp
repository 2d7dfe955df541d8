#include "chutelab/core/image.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "chutelab/core/error.h"

namespace chutelab {
namespace {

namespace fs = std::filesystem;

class ImageTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("chutelab_image_" +
            std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }
  fs::path dir_;
};

cv::Mat Ramp16(int rows, int cols) {
  cv::Mat image(rows, cols, CV_16UC1);
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c)
      image.at<std::uint16_t>(r, c) = static_cast<std::uint16_t>(r * 1000 + c * 7 + 3);
  }
  return image;
}

TEST_F(ImageTest, SixteenBitTiffRoundTripsValues) {
  const cv::Mat image = Ramp16(40, 50);
  WriteImage(Path("a.tif"), image);
  const cv::Mat back = ReadImage(Path("a.tif"));
  ASSERT_EQ(back.type(), CV_16UC1);
  EXPECT_EQ(cv::countNonZero(back != image), 0);
}

TEST_F(ImageTest, SixteenBitPngAndEightBitBmpKeepDepth) {
  const cv::Mat image16 = Ramp16(20, 30);
  WriteImage(Path("a.png"), image16);
  EXPECT_EQ(ReadImage(Path("a.png")).type(), CV_16UC1);
  EXPECT_EQ(cv::countNonZero(ReadImage(Path("a.png")) != image16), 0);
  cv::Mat image8(20, 30, CV_8UC1, cv::Scalar(77));
  WriteImage(Path("b.bmp"), image8);
  EXPECT_EQ(ReadImage(Path("b.bmp")).type(), CV_8UC1);
  EXPECT_THROW(WriteImage(Path("c.bmp"), image16), InputError);
}

TEST_F(ImageTest, MultipageTiffRoundTrips) {
  std::vector<cv::Mat> pages = {Ramp16(10, 12), Ramp16(10, 12) + 5, Ramp16(10, 12) + 9};
  WriteMultipageTiff(Path("m.tif"), pages);
  const auto back = ReadImagePages(Path("m.tif"));
  ASSERT_EQ(back.size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) EXPECT_EQ(cv::countNonZero(back[i] != pages[i]), 0);
}

TEST_F(ImageTest, GreyStoredAsRgbIsAcceptedColourIsRefused) {
  cv::Mat grey(8, 8, CV_8UC3, cv::Scalar(10, 10, 10));
  cv::imwrite(Path("grey.png"), grey);
  EXPECT_EQ(ReadImage(Path("grey.png")).type(), CV_8UC1);
  cv::Mat colour(8, 8, CV_8UC3, cv::Scalar(10, 20, 30));
  cv::imwrite(Path("colour.png"), colour);
  try {
    ReadImage(Path("colour.png"));
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("colour image"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("colour.png"), std::string::npos);
  }
}

TEST_F(ImageTest, MissingCorruptAndFolderAreInputErrors) {
  EXPECT_THROW(ReadImage(Path("none.png")), InputError);
  std::ofstream(Path("corrupt.png")) << "not a png at all";
  EXPECT_THROW(ReadImage(Path("corrupt.png")), InputError);
  EXPECT_THROW(ReadImage(dir_.string()), InputError);
}

TEST_F(ImageTest, MismatchedGeometryIsNamed) {
  cv::Mat a(10, 10, CV_8UC1), b(10, 12, CV_8UC1), c(10, 10, CV_16UC1);
  EXPECT_NO_THROW(CheckSameGeometry(a, "a", a, "a"));
  EXPECT_THROW(CheckSameGeometry(a, "a", b, "b"), InputError);
  EXPECT_THROW(CheckSameGeometry(a, "a", c, "c"), InputError);
}

TEST(NaturalSort, NumbersCompareByValue) {
  EXPECT_TRUE(NaturalLess("img9.png", "img10.png"));
  EXPECT_FALSE(NaturalLess("img10.png", "img9.png"));
  EXPECT_TRUE(NaturalLess("a2b1", "a2b3"));
  EXPECT_TRUE(NaturalLess("a", "b"));
  EXPECT_FALSE(NaturalLess("a", "a"));
}

TEST_F(ImageTest, SequencesFromPatternAndGlob) {
  cv::Mat frame(6, 6, CV_8UC1, cv::Scalar(1));
  for (int i : {1, 2, 3, 10}) WriteImage(Path("f" + std::to_string(i) + ".png"), frame);
  const auto glob = ImageSequence::FromPattern(Path("f*.png"));
  ASSERT_EQ(glob.size(), 4u);
  EXPECT_EQ(fs::path(glob.path(3)).filename(), "f10.png");
  EXPECT_EQ(fs::path(glob.path(0)).filename(), "f1.png");
  const auto printf = ImageSequence::FromPattern(Path("f%d.png"));
  EXPECT_EQ(printf.size(), 3u);  // stops at the first gap
  EXPECT_THROW(ImageSequence::FromPattern(Path("g*.png")), InputError);
  EXPECT_THROW(ImageSequence::FromPattern(Path("g%05d.png")), InputError);
}

TEST_F(ImageTest, SequenceFrameOfAnotherSizeIsNamed) {
  WriteImage(Path("s0.png"), cv::Mat(6, 6, CV_8UC1, cv::Scalar(1)));
  WriteImage(Path("s1.png"), cv::Mat(6, 7, CV_8UC1, cv::Scalar(1)));
  const auto sequence = ImageSequence::FromPattern(Path("s%d.png"));
  EXPECT_NO_THROW(sequence.Read(0));
  try {
    sequence.Read(1);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("frame 1"), std::string::npos) << e.what();
  }
  EXPECT_THROW(sequence.Read(5), InputError);
}

}  // namespace
}  // namespace chutelab
