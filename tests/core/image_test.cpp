#include "chutelab/core/image.h"

#include <gtest/gtest.h>
#include <sys/stat.h>

#include <filesystem>
#include <fstream>
#include <future>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "chutelab/core/config.h"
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
  // Read as one image, the stack is refused, not its page 0 (issue 31, item 9).
  try {
    ReadImage(Path("m.tif"));
    FAIL() << "page 0 of a 3-page TIFF read as the image";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("multi-page TIFF (3 pages)"), std::string::npos)
        << e.what();
  }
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

// A colour image whose three channels all differ, so a swapped or dropped channel shows.
cv::Mat ColourRamp(int depth) {
  cv::Mat image(6, 10, CV_MAKETYPE(depth, 3));
  const double scale = depth == CV_16U ? 257 : 1;
  for (int r = 0; r < image.rows; ++r) {
    for (int c = 0; c < image.cols; ++c) {
      const cv::Vec3d bgr(10 + 20 * c, 200 - 30 * r, 7 * (r + c));
      for (int ch = 0; ch < 3; ++ch) {
        if (depth == CV_16U) {
          image.at<cv::Vec3w>(r, c)[ch] = static_cast<std::uint16_t>(bgr[ch] * scale);
        } else {
          image.at<cv::Vec3b>(r, c)[ch] = static_cast<std::uint8_t>(bgr[ch]);
        }
      }
    }
  }
  return image;
}

TEST_F(ImageTest, ColourPngAndTiffRoundTripInBothDepths) {
  for (const int depth : {CV_8U, CV_16U}) {
    for (const std::string ext : {".png", ".tif"}) {
      const cv::Mat image = ColourRamp(depth);
      const std::string path = Path("colour" + std::to_string(depth) + ext);
      WriteColourImage(path, image);
      const cv::Mat back = ReadImageKeepingColour(path);
      ASSERT_EQ(back.type(), image.type()) << path;
      EXPECT_EQ(cv::norm(back, image, cv::NORM_INF), 0) << path;
      // The file is RGB: OpenCV's own reader (BGR in memory) agrees channel for channel.
      const cv::Mat theirs = cv::imread(path, cv::IMREAD_UNCHANGED);
      EXPECT_EQ(cv::norm(theirs, image, cv::NORM_INF), 0) << path;
      // The grey readers still refuse it.
      EXPECT_THROW(ReadImage(path), InputError) << path;
    }
  }
  const cv::Mat grey(8, 8, CV_8UC1, cv::Scalar(9));
  WriteImage(Path("grey.png"), grey);
  EXPECT_EQ(ReadImageKeepingColour(Path("grey.png")).type(), CV_8UC1);
  EXPECT_THROW(WriteColourImage(Path("x.png"), grey), InputError);
  EXPECT_THROW(WriteColourImage(Path("x.bmp"), ColourRamp(CV_8U)), IoError);
}

TEST_F(ImageTest, BayerMosaicSamplesTheNamedFilterAndDemosaicsBack) {
  // A pure red scene: only the red sites of the tile see it.
  const cv::Mat red(8, 8, CV_8UC3, cv::Scalar(0, 0, 200));
  struct Case {
    BayerPattern pattern;
    int red_row, red_col;
  };
  for (const Case& c : {Case{BayerPattern::kRggb, 0, 0}, Case{BayerPattern::kBggr, 1, 1},
                        Case{BayerPattern::kGrbg, 0, 1}, Case{BayerPattern::kGbrg, 1, 0}}) {
    const cv::Mat raw = Mosaic(red, c.pattern);
    ASSERT_EQ(raw.type(), CV_8UC1);
    for (int r = 0; r < 2; ++r) {
      for (int col = 0; col < 2; ++col) {
        const bool red_site = r == c.red_row && col == c.red_col;
        EXPECT_EQ(raw.at<std::uint8_t>(r + 2, col + 4), red_site ? 200 : 0);
      }
    }
    // A uniform colour comes back as itself away from the border, in both depths.
    for (const int depth : {CV_8U, CV_16U}) {
      cv::Mat scene(16, 16, CV_MAKETYPE(depth, 3), cv::Scalar(40, 120, 200));
      const cv::Mat back = Demosaic(Mosaic(scene, c.pattern), c.pattern);
      ASSERT_EQ(back.type(), scene.type());
      const cv::Rect inner(2, 2, 12, 12);
      EXPECT_LE(cv::norm(back(inner), scene(inner), cv::NORM_INF), 1)
          << EnumToString(kBayerPatternNames, c.pattern) << " depth " << depth;
    }
  }
  EXPECT_THROW(Demosaic(cv::Mat(7, 8, CV_8UC1), BayerPattern::kRggb), InputError);
  EXPECT_THROW(Demosaic(cv::Mat(8, 8, CV_8UC3), BayerPattern::kRggb), InputError);
  EXPECT_THROW(Demosaic(cv::Mat(8, 8, CV_8UC1), BayerPattern::kNone), InputError);
}

// Bytes of a little-endian, uncompressed, one-strip TIFF (8-bit, one sample).
std::string MinimalTiff(std::uint32_t width, std::uint32_t height, std::uint16_t photometric,
                        const std::string& pixels) {
  std::string out("II*\0\x08\0\0\0", 8);
  auto put16 = [&](std::uint16_t v) { out.append({char(v & 0xff), char(v >> 8)}); };
  auto put32 = [&](std::uint32_t v) {
    for (int i = 0; i < 4; ++i) out.push_back(char((v >> (8 * i)) & 0xff));
  };
  const std::uint32_t data_at = 8 + 2 + 8 * 12 + 4;
  put16(8);
  auto entry = [&](std::uint16_t tag, std::uint16_t type, std::uint32_t value) {
    put16(tag);
    put16(type);
    put32(1);
    put32(value);
  };
  entry(256, 4, width);
  entry(257, 4, height);
  entry(258, 3, 8);
  entry(259, 3, 1);
  entry(262, 3, photometric);
  entry(273, 4, data_at);
  entry(278, 4, height);
  entry(279, 4, static_cast<std::uint32_t>(pixels.size()));
  put32(0);
  return out + pixels;
}

TEST_F(ImageTest, WritingATiffLeavesTheCallersPixelsAlone) {
  const cv::Mat image = Ramp16(8, 9);
  const cv::Mat copy = image.clone();
  WriteImage(Path("p.tif"), image);  // libtiff's predictor works in place on what it is given
  EXPECT_EQ(cv::countNonZero(image != copy), 0);
}

TEST_F(ImageTest, MinIsWhiteTiffIsInvertedAndAGreyBmpIsAccepted) {
  std::ofstream(Path("w.tif"), std::ios::binary)
      << MinimalTiff(2, 2, 0, std::string("\0\x10\xf0\xff", 4));
  const cv::Mat white = ReadImage(Path("w.tif"));
  ASSERT_EQ(white.type(), CV_8UC1);
  EXPECT_EQ(white.at<std::uint8_t>(0, 0), 255);
  EXPECT_EQ(white.at<std::uint8_t>(1, 1), 0);
  // 24-bit BGR with equal channels, 2x1 px, rows padded to 4 bytes.
  std::string bmp("BM", 2);
  auto put32 = [&](std::uint32_t v) {
    for (int i = 0; i < 4; ++i) bmp.push_back(char((v >> (8 * i)) & 0xff));
  };
  put32(14 + 40 + 8);
  put32(0);
  put32(14 + 40);
  put32(40);
  put32(2);
  put32(1);
  bmp.append(std::string("\x01\0\x18\0", 4));
  bmp.append(std::string(24, '\0'));
  bmp.append(std::string("\x07\x07\x07\xc8\xc8\xc8\0\0", 8));
  std::ofstream(Path("g.bmp"), std::ios::binary) << bmp;
  const cv::Mat grey = ReadImage(Path("g.bmp"));
  ASSERT_EQ(grey.type(), CV_8UC1);
  EXPECT_EQ(grey.at<std::uint8_t>(0, 0), 7);
  EXPECT_EQ(grey.at<std::uint8_t>(0, 1), 200);
}

// The InputError that reading the fuzz seed `name` (tests/fuzz/seeds/image) gives; a failure if
// it is read.
std::string RefusalOfSeed(const std::string& name) {
  try {
    ReadImage(std::string(CHUTELAB_SOURCE_DIR) + "/tests/fuzz/seeds/image/" + name);
    ADD_FAILURE() << name << " was read";
  } catch (const InputError& e) {
    return e.what();
  }
  return {};
}

// fuzz_image's finding (a planar TIFF claiming 46766 samples a pixel overran the buffer that
// a Mat of wrapped-around channel count gave): a one-line refusal.
TEST_F(ImageTest, TiffWithMoreSamplesAPixelThanAMatHoldsIsRefused) {
  const std::string why = RefusalOfSeed("finding_46766_samples.tif");
  EXPECT_NE(why.find("46766 samples a pixel"), std::string::npos) << why;
}

// Issue 31 row 15: a 572-byte TIFF whose header claims 1.18 GB of pixels (found by
// bench/fuzz/run under its 1 GiB memory bound) is refused before the allocation.
TEST_F(ImageTest, AnImageClaimingMoreThanTheDecodedLimitIsRefusedBeforeAllocating) {
  const std::string why = RefusalOfSeed("finding_tiff_claiming_1gb.tif");
  EXPECT_NE(why.find("CHUTELAB_MAX_IMAGE_BYTES"), std::string::npos) << why;
}

TEST_F(ImageTest, TiffHeaderClaimingTenToTheTwelvePixelsIsACleanError) {
  const std::string path = Path("huge.tif");
  std::ofstream(path, std::ios::binary) << MinimalTiff(1000000, 1000000, 1, "abcd");
  ::testing::internal::CaptureStderr();
  try {
    ReadImage(path);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()).rfind(path + ": ", 0), 0u) << e.what();
  }
  EXPECT_EQ(::testing::internal::GetCapturedStderr(), "");
}

// Decoding holds no process-wide lock (it used to, around an fd-2 capture): threads decode at
// once and get what one thread gets.
TEST_F(ImageTest, ImagesDecodeInParallelThreads) {
  WriteImage(Path("r.png"), Ramp16(64, 80));
  WriteImage(Path("r.tif"), Ramp16(64, 80));
  std::vector<std::future<int>> runs;
  for (int t = 0; t < 4; ++t) {
    runs.push_back(std::async(std::launch::async, [&] {
      int differing = 0;
      for (int i = 0; i < 20; ++i) {
        differing += cv::countNonZero(ReadImage(Path(i % 2 ? "r.png" : "r.tif")) != Ramp16(64, 80));
      }
      return differing;
    }));
  }
  for (auto& run : runs) EXPECT_EQ(run.get(), 0);
}

TEST_F(ImageTest, MissingCorruptAndFolderAreInputErrors) {
  EXPECT_THROW(ReadImage(Path("none.png")), InputError);
  // A FIFO would block the read forever, a device never end it.
  ASSERT_EQ(::mkfifo(Path("fifo.png").c_str(), 0600), 0);
  EXPECT_THROW(ReadImage(Path("fifo.png")), InputError);
  EXPECT_THROW(ReadImage("/dev/zero"), InputError);
  std::ofstream(Path("corrupt.png")) << "not a png at all";
  EXPECT_THROW(ReadImage(Path("corrupt.png")), InputError);
  EXPECT_THROW(ReadImage(dir_.string()), InputError);
}

// Netpbm written here byte by byte to the format's layout (netpbm.sourceforge.net: pgm, ppm),
// independently of the reader: the same pixels as the PNG of the same frame, bit for bit.
std::string Netpbm(const std::string& magic, const cv::Mat& image, int maxval,
                   const std::string& comment = "") {
  std::string out = magic + "\n" + (comment.empty() ? "" : "# " + comment + "\n") +
                    std::to_string(image.cols) + " " + std::to_string(image.rows) + "\n" +
                    std::to_string(maxval) + "\n";
  const bool plain = magic == "P2" || magic == "P3";
  const int channels = image.channels();
  for (int r = 0; r < image.rows; ++r) {
    for (int c = 0; c < image.cols; ++c) {
      for (int k = 0; k < channels; ++k) {
        // RGB on disk, BGR in OpenCV.
        const int ch = channels == 3 ? 2 - k : 0;
        const unsigned v = image.depth() == CV_16U ? image.ptr<std::uint16_t>(r)[c * channels + ch]
                                                   : image.ptr<std::uint8_t>(r)[c * channels + ch];
        if (plain) {
          out += std::to_string(v) + ((c + 1 == image.cols && k + 1 == channels) ? "\n" : " ");
        } else if (maxval > 255) {
          out += static_cast<char>(v >> 8);
          out += static_cast<char>(v & 0xff);
        } else {
          out += static_cast<char>(v);
        }
      }
    }
  }
  return out;
}

TEST_F(ImageTest, NetpbmGreyAndColourReadAsTheirPngBitForBit) {
  cv::Mat grey8(12, 17, CV_8UC1);
  cv::randu(grey8, 0, 256);
  cv::Mat grey12(9, 13, CV_16UC1);
  cv::randu(grey12, 0, 4096);  // a 12-bit camera: maxval 4095
  cv::Mat grey16 = Ramp16(7, 11);
  cv::Mat colour8(6, 5, CV_8UC3);
  cv::randu(colour8, 0, 256);
  cv::Mat colour16(4, 6, CV_16UC3);
  cv::randu(colour16, 0, 65536);
  struct Case {
    std::string name, magic;
    cv::Mat image;
    int maxval;
  };
  const std::vector<Case> cases = {
      {"p5_8.pgm", "P5", grey8, 255},     {"p2_8.pgm", "P2", grey8, 255},
      {"p5_12.pgm", "P5", grey12, 4095},  {"p2_12.pgm", "P2", grey12, 4095},
      {"p5_16.pgm", "P5", grey16, 65535}, {"p6_8.ppm", "P6", colour8, 255},
      {"p3_8.ppm", "P3", colour8, 255},   {"p6_16.ppm", "P6", colour16, 65535}};
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    std::ofstream(Path(c.name), std::ios::binary)
        << Netpbm(c.magic, c.image, c.maxval, "made by a test");
    const std::string png = Path(c.name + ".png");
    if (c.image.channels() == 1) {
      WriteImage(png, c.image);
      const cv::Mat back = ReadImage(Path(c.name));
      ASSERT_EQ(back.type(), c.image.type());
      EXPECT_EQ(cv::countNonZero(back != ReadImage(png)), 0);
    } else {
      WriteColourImage(png, c.image);
      const cv::Mat back = ReadImageKeepingColour(Path(c.name));
      ASSERT_EQ(back.type(), c.image.type());
      const cv::Mat png_back = ReadImageKeepingColour(png);
      EXPECT_EQ(cv::norm(back, png_back, cv::NORM_INF), 0);
      EXPECT_THROW(ReadImage(Path(c.name)), InputError);  // colour is not averaged into grey
    }
  }
  // Grey stored as PPM (three equal channels) is grey.
  cv::Mat grey3;
  cv::cvtColor(grey8, grey3, cv::COLOR_GRAY2BGR);
  std::ofstream(Path("grey.ppm"), std::ios::binary) << Netpbm("P6", grey3, 255);
  EXPECT_EQ(cv::countNonZero(ReadImage(Path("grey.ppm")) != grey8), 0);
}

// Headers that lie, truncated pixels, samples above maxval: one InputError naming the file, and
// nothing allocated beyond what the file can hold.
TEST_F(ImageTest, DamagedNetpbmIsACleanErrorAndUnknownFormatsAreNamed) {
  cv::Mat grey(8, 8, CV_8UC1, cv::Scalar(9));
  const std::string good = Netpbm("P5", grey, 255);
  const std::vector<std::pair<std::string, std::string>> bad = {
      {"zero.pgm", "P5\n0 8\n255\n" + good.substr(good.size() - 64)},
      {"huge.pgm", "P5\n2147483648 2147483648\n255\n" + good.substr(good.size() - 64)},
      {"claims.pgm", "P5\n100000 100000\n255\n" + good.substr(good.size() - 64)},
      {"maxval0.pgm", "P5\n8 8\n0\n" + good.substr(good.size() - 64)},
      {"maxval.pgm", "P5\n8 8\n70000\n" + good.substr(good.size() - 64)},
      {"negative.pgm", "P5\n-8 8\n255\n" + good.substr(good.size() - 64)},
      {"truncated.pgm", good.substr(0, good.size() - 10)},
      {"above.pgm", Netpbm("P2", grey, 8)},
      {"text.pgm", "P2\n2 2\n255\n1 2 x 4\n"},
      {"header.pgm", "P5\n8"}};
  // The message of reading `bytes` as a file `name`; empty if it was accepted.
  auto refusal = [&](const std::string& name, const std::string& bytes) {
    std::ofstream(Path(name), std::ios::binary) << bytes;
    try {
      ReadImage(Path(name));
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  for (const auto& [name, bytes] : bad) {
    const std::string what = refusal(name, bytes);
    EXPECT_EQ(what.rfind(Path(name) + ": ", 0), 0u) << name << ": " << what;
    EXPECT_EQ(what.find('\n'), std::string::npos) << what;
  }
  // A JPEG is read (with a warning); a damaged one is a clean error naming JPEG.
  const std::string jpeg = refusal("photo.jpg", std::string("\xff\xd8\xff\xe0", 4) + "JFIF");
  EXPECT_EQ(jpeg.rfind(Path("photo.jpg") + ": cannot decode image (JPEG", 0), 0u) << jpeg;
  EXPECT_EQ(jpeg.find('\n'), std::string::npos) << jpeg;
  const std::vector<std::pair<std::string, std::string>> unknown = {
      {"movie.cine", "CI\x2c"}, {"empty.png", ""}, {"bitmap.pbm", "P4\n8 8\n"}};
  std::map<std::string, std::string> message;
  for (const auto& [name, bytes] : unknown) {
    message[name] = refusal(name, bytes);
    EXPECT_NE(message[name].find("PNG, TIFF"), std::string::npos) << name << ": " << message[name];
    EXPECT_NE(message[name].find("Netpbm"), std::string::npos) << message[name];
  }
  EXPECT_NE(message["movie.cine"].find("Phantom"), std::string::npos);
  EXPECT_NE(message["empty.png"].find("empty"), std::string::npos);
  EXPECT_NE(message["bitmap.pbm"].find("P4"), std::string::npos);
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
  // A gap inside a pattern is named, not the silent end of the sequence (issue 31, item 6).
  try {
    ImageSequence::FromPattern(Path("f%d.png"));
    FAIL() << "frames 4-9 missing, 10 there: no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("frame 4 (" + Path("f4.png") + ") is missing"),
              std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find("1 later frame(s) follow from " + Path("f10.png")),
              std::string::npos)
        << e.what();
  }
  fs::remove(Path("f10.png"));
  EXPECT_EQ(ImageSequence::FromPattern(Path("f%d.png")).size(), 3u);  // no gap: 1-3
  WriteImage(Path("f0012.png"), frame);                               // not a name "f%d.png" writes
  EXPECT_EQ(ImageSequence::FromPattern(Path("f%d.png")).size(), 3u);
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
