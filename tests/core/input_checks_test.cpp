// Issue 16 (input side): every number checked where it enters, --set errors blamed on --set,
// duplicate keys refused, list overrides that keep the other elements, patterns that are never
// printf formats, a bounded --threads and image errors that are one line.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "chutelab/core/config.h"
#include "chutelab/core/error.h"
#include "chutelab/core/image.h"
#include "chutelab/core/limits.h"
#include "chutelab/core/runtime.h"

namespace chutelab {
namespace {

namespace fs = std::filesystem;

// The message of the InputError `body` throws ("" if it throws none).
template <class Body>
std::string InputErrorOf(Body&& body) {
  try {
    body();
  } catch (const InputError& e) {
    return e.what();
  }
  return {};
}

TEST(Limits, RangeProblemNamesWhatIsWrong) {
  EXPECT_EQ(RangeProblem(1.0, 0.0, 2.0), "");
  EXPECT_NE(RangeProblem(std::nan(""), 0.0, 2.0).find("finite"), std::string::npos);
  EXPECT_NE(RangeProblem(INFINITY, 0.0, 2.0).find("finite"), std::string::npos);
  EXPECT_NE(RangeProblem(1e-320, 1e-9, 1e3).find("must be in [1e-09, 1000]"), std::string::npos)
      << RangeProblem(1e-320, 1e-9, 1e3);
  EXPECT_FALSE(IsFiniteInRange(std::nan(""), -1e300, 1e300));
}

TEST(Limits, SizeProblemBeforeAllocation) {
  EXPECT_EQ(SizeProblem(1e6, 8), "");
  EXPECT_NE(SizeProblem(1e62, 1), "");    // render piv of 10^62 px
  EXPECT_NE(SizeProblem(1e9, 1024), "");  // DEM fields of 10^9 cells, 1 KB each
  EXPECT_NE(SizeProblem(-1, 8), "");
  EXPECT_NE(SizeProblem(std::nan(""), 8), "");
}

// Row 8: non-finite settings are refused where they enter, naming the key and the file.
TEST(ConfigNumbers, NonFiniteValuesAreRefusedNamingKeyAndFile) {
  for (const char* text : {".nan", ".inf", "-.inf", ".NaN"}) {
    const Config config =
        Config::FromString(std::string("piv: {dt_s: ") + text + "}", "scene.yaml");
    double dt_s = 1e-3;
    const std::string message =
        InputErrorOf([&] { config.Root().Child("piv").Get("dt_s", &dt_s); });
    EXPECT_NE(message.find("scene.yaml: piv.dt_s must be a finite number"), std::string::npos)
        << text << ": " << message;
  }
  const Config list = Config::FromString("compare: {stations: [0.1, .nan]}", "c.yaml");
  std::vector<double> stations;
  EXPECT_NE(InputErrorOf([&] {
              list.Root().Child("compare").Get("stations", &stations);
            }).find("c.yaml: compare.stations must be a list of finite numbers"),
            std::string::npos);
  const Config vector = Config::FromString("feed: {velocity: [0, .inf, 0]}", "s.yaml");
  Eigen::Vector3d velocity = Eigen::Vector3d::Zero();
  EXPECT_NE(InputErrorOf([&] {
              vector.Root().Child("feed").Get("velocity", &velocity);
            }).find("s.yaml: feed.velocity"),
            std::string::npos);
}

TEST(ConfigNumbers, IntegersOutOfTheirTypeAreRefusedNotCastUndefined) {
  const Config config = Config::FromString("a: {n: 1e30, m: -1, k: 1e3, w: 2.5}", "x.yaml");
  const ConfigNode a = config.Root().Child("a");
  int n = 0;
  EXPECT_NE(InputErrorOf([&] { a.Get("n", &n); }).find("x.yaml: a.n must be a whole number in"),
            std::string::npos);
  std::size_t m = 0;
  EXPECT_NE(InputErrorOf([&] { a.Get("m", &m); }).find("a.m must be a whole number in [0,"),
            std::string::npos);
  int k = 0;
  a.Get("k", &k);
  EXPECT_EQ(k, 1000);
  int w = 0;
  EXPECT_NE(InputErrorOf([&] { a.Get("w", &w); }).find("must be a whole number, got '2.5'"),
            std::string::npos);
}

TEST(ConfigNumbers, GetInRangeUsesTheOneHelper) {
  const Config config = Config::FromString("piv: {dt_s: 1e-320}", "p.yaml");
  double dt_s = 0;
  const std::string message =
      InputErrorOf([&] { config.Root().Child("piv").GetInRange("dt_s", &dt_s, 1e-9, 1e3); });
  EXPECT_NE(message.find("p.yaml: piv.dt_s must be in [1e-09, 1000]"), std::string::npos)
      << message;
}

// Row 15: an error in a value given with --set names the --set, not the --config file.
TEST(ConfigOverrides, ErrorsAreBlamedOnTheSetThatGaveTheKey) {
  Config config = Config::FromString("piv: {dt_s: 0.001, px_per_m: 1000}", "run.yaml");
  config.ApplyOverride("piv.dt_s=.nan");
  const ConfigNode piv = config.Root().Child("piv");
  double dt_s = 0, px_per_m = 0;
  EXPECT_EQ(InputErrorOf([&] { piv.Get("dt_s", &dt_s); }),
            "--set 'piv.dt_s=.nan': piv.dt_s must be a finite number, got '.nan'");
  piv.Get("px_per_m", &px_per_m);
  EXPECT_EQ(InputErrorOf([&] { piv.Fail("px_per_m", "is wrong"); }),
            "run.yaml: piv.px_per_m is wrong");
  // IsValid messages start with a key path, relative or absolute.
  EXPECT_EQ(piv.SourceFor("dt_s = nan: must be positive"), "--set 'piv.dt_s=.nan'");
  EXPECT_EQ(piv.SourceFor("piv.dt_s = nan: must be positive"), "--set 'piv.dt_s=.nan'");
  EXPECT_EQ(piv.SourceFor("px_per_m = 5: too small"), "run.yaml");
  EXPECT_EQ(config.Root().SourceFor("piv: the two settings disagree"),
            "run.yaml with --set 'piv.dt_s=.nan'");

  Config unknown = Config::FromString("piv: {dt_s: 0.001}", "run.yaml");
  unknown.ApplyOverride("piv.dt=0.002");
  unknown.Root().Child("piv").Get("dt_s", &dt_s);
  EXPECT_EQ(InputErrorOf([&] {
              unknown.CheckUnknownKeys();
            }).rfind("--set 'piv.dt=0.002': unknown key 'piv.dt'", 0),
            0u)
      << InputErrorOf([&] { unknown.CheckUnknownKeys(); });

  Config list = Config::FromString("", "run.yaml");
  list.ApplyOverride("piv.passes[1].window=abc");
  int window = 0;
  const auto passes = list.Root().Child("piv").ChildList("passes", 2);
  EXPECT_EQ(InputErrorOf([&] {
              passes[1].Get("window", &window);
            }).rfind("--set 'piv.passes[1].window=abc'", 0),
            0u);
}

// Row 15: yaml-cpp keeps the first of two equal keys; the file is refused instead.
TEST(ConfigDuplicates, DuplicateKeysAreAnErrorNamingTheLines) {
  const std::string message = InputErrorOf(
      [] { Config::FromString("piv:\n  dt_s: 0.001\n  px_per_m: 10\n  dt_s: 0.002\n", "d.yaml"); });
  EXPECT_EQ(message, "d.yaml:4: duplicate key 'piv.dt_s' (first given on line 2)");
  EXPECT_NE(InputErrorOf([] { Config::FromString("piv: {}\npiv: {}\n", "top.yaml"); }), "");
  EXPECT_NE(InputErrorOf([] {
              Config::FromString("a:\n  - {w: 1, w: 2}\n", "l.yaml");
            }).find("duplicate key 'a[0].w'"),
            std::string::npos);
  Config config;
  EXPECT_NE(InputErrorOf([&] { config.ApplyOverride("piv={dt_s: 1, dt_s: 2}"); }), "");
  // A map key that is itself a list (YAML's "? [a, b]") made CheckUnknownKeys throw a YAML error.
  EXPECT_NE(InputErrorOf([] {
              Config::FromString("piv:\n  ? [a, b]\n  : 1\n", "k.yaml");
            }).find("k.yaml:2: a key in piv is not a name"),
            std::string::npos);
}

// Row 14: "--set piv.passes[0].window=64" (docs/cli.md) changes pass 0 and keeps pass 1.
TEST(ConfigOverrides, SettingOneElementOfADefaultListKeepsTheOthers) {
  Config config;
  config.ApplyOverride("piv.passes[0].window=64");
  const auto passes = config.Root().Child("piv").ChildList("passes", 2);
  ASSERT_EQ(passes.size(), 2u);
  int window0 = 32, window1 = 16;
  passes[0].Get("window", &window0);
  passes[1].Get("window", &window1);
  EXPECT_EQ(window0, 64);
  EXPECT_EQ(window1, 16);

  // A list the file gives is the user's list: --set extends or edits it.
  Config given = Config::FromString("piv: {passes: [{window: 48}]}", "f.yaml");
  given.ApplyOverride("piv.passes[0].window=64");
  EXPECT_EQ(given.Root().Child("piv").ChildList("passes", 2).size(), 1u);
  Config extended = Config::FromString("piv: {passes: [{window: 48}]}", "f.yaml");
  extended.ApplyOverride("piv.passes[1].window=8");
  EXPECT_EQ(extended.Root().Child("piv").ChildList("passes", 2).size(), 2u);
  Config far;
  EXPECT_NE(InputErrorOf([&] { far.ApplyOverride("piv.passes[99999999].window=8"); }), "");
  EXPECT_NE(InputErrorOf([&] { far.ApplyOverride("[0]=8"); }), "");
}

// Row 6: --threads is bounded.
TEST(Threads, ThreadCountIsBoundedWithAMessage) {
  const std::string message = InputErrorOf([] { SetThreadCount(100000); });
  EXPECT_NE(message.find("--threads 100000: must be in [0, "), std::string::npos) << message;
  EXPECT_NE(InputErrorOf([] { SetThreadCount(-1); }), "");
  EXPECT_EQ(InputErrorOf([] { SetThreadCount(MaxThreadCount()); }), "");
  SetThreadCount(0);
}

class InputFiles : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("chutelab_input_" +
            std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }
  void WriteFrame(const std::string& path) const {
    fs::create_directories(fs::path(path).parent_path());
    cv::imwrite(path, cv::Mat(4, 4, CV_8UC1, cv::Scalar(7)));
  }
  fs::path dir_;
};

// Row 5: the user's pattern is never a printf format.
TEST_F(InputFiles, PatternsWithPercentSOrNAreNamesNotFormats) {
  for (const char* bad :
       {"frame_%s.png", "frame_%n.png", "%n%n%n%n%s%s%s", "a%99999999d.png", "%5$s.png", "%"}) {
    const std::string pattern = Path(bad);
    EXPECT_NE(InputErrorOf([&] { ImageSequence::FromPattern(pattern); }).find("no file matches"),
              std::string::npos)
        << bad;
  }
  // A folder named s%sx holding frames numbered by %05d; "%%" is a literal '%'.
  WriteFrame(Path("s%sx/00000.png"));
  WriteFrame(Path("s%sx/00001.png"));
  WriteFrame(Path("p%d/f_3.png"));
  const ImageSequence folder = ImageSequence::FromPattern(Path("s%sx/%05d.png"));
  ASSERT_EQ(folder.size(), 2u);
  EXPECT_EQ(folder.path(1), Path("s%sx/00001.png"));
  const ImageSequence literal = ImageSequence::FromPattern(Path("p%%d/f_%d.png"));
  ASSERT_EQ(literal.size(), 1u);
  EXPECT_EQ(literal.path(0), Path("p%d/f_3.png"));
  EXPECT_NE(InputErrorOf([&] {
              ImageSequence::FromPattern(Path("%d/%05d.png"));
            }).find("more than one frame-number field"),
            std::string::npos);
  // A '%' that is no frame field is part of the name, so a glob still finds the files.
  EXPECT_EQ(ImageSequence::FromPattern(Path("s%sx/*.png")).size(), 2u);
}

// Row 15: a truncated PNG or TIFF is one line naming the file; libpng prints nothing.
TEST_F(InputFiles, TruncatedImagesGiveOneLineAndNoLibraryOutput) {
  cv::Mat image(64, 64, CV_16UC1);
  cv::randu(image, 0, 65535);
  for (const char* name : {"t.png", "t.tif"}) {
    const std::string whole = Path(std::string("whole_") + name);
    ASSERT_TRUE(cv::imwrite(whole, image));
    const auto size = fs::file_size(whole);
    for (const double fraction : {0.3, 0.6, 0.95}) {
      const std::string cut = Path(std::to_string(fraction) + name);
      fs::copy_file(whole, cut);
      fs::resize_file(cut, static_cast<std::uintmax_t>(fraction * static_cast<double>(size)));
      ::testing::internal::CaptureStderr();
      const std::string message = InputErrorOf([&] { ReadImage(cut); });
      const std::string printed = ::testing::internal::GetCapturedStderr();
      EXPECT_EQ(message.rfind(cut + ": ", 0), 0u) << message;
      EXPECT_EQ(message.find('\n'), std::string::npos) << message;
      EXPECT_EQ(printed, "") << cut;
    }
  }
}

// A 100-byte PNG whose header claims 60000 x 60000 px makes OpenCV allocate 3.6 GB before it
// reads a pixel (its own limit is 2^30 px): refused from the header.
TEST_F(InputFiles, PngHeaderClaimingMorePixelsThanTheFileHoldsIsRefusedBeforeDecoding) {
  const std::string path = Path("huge.png");
  ASSERT_TRUE(cv::imwrite(path, cv::Mat(8, 8, CV_8UC1, cv::Scalar(3))));
  std::fstream file(path, std::ios::in | std::ios::out | std::ios::binary);
  const unsigned char side[4] = {0x00, 0x00, 0xea, 0x60};  // 60000, big-endian
  file.seekp(16);
  file.write(reinterpret_cast<const char*>(side), 4);
  file.write(reinterpret_cast<const char*>(side), 4);
  file.close();
  const std::string message = InputErrorOf([&] { ReadImage(path); });
  EXPECT_NE(message.find(path + ": the PNG header claims 60000x60000 px"), std::string::npos)
      << message;
  EXPECT_NE(InputErrorOf([&] { ReadImagePages(path); }), "");
}

}  // namespace
}  // namespace chutelab
