// ProcessPairs: many pairs spread over threads give each pair's ProcessPair field, bit for bit,
// in pair order; a failing pair stops the run with its own error. The command's pair files and
// their loader; ensemble averages.
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include <atomic>
#include <filesystem>
#include <functional>
#include <stdexcept>
#include <string>

#include "chutelab/core/error.h"
#include "chutelab/core/image.h"
#include "chutelab/piv/average.h"
#include "chutelab/piv/sequence.h"
#include "chutelab/synth/particle_images.h"

namespace chutelab::piv {
namespace {

synth::ImagePair Pair(std::size_t k) {
  synth::ParticleImageOptions image;
  image.width = 128;
  image.height = 96;
  image.seed = 300 + k;
  return synth::RenderParticlePair(image, synth::AnalyticFlow::Uniform(0.3 * k, -0.2 * k));
}

TEST(ProcessPairsTest, SameFieldsAsOnePairAtATimeInPairOrder) {
  constexpr std::size_t kPairs = 5;
  std::vector<synth::ImagePair> pairs;
  for (std::size_t k = 0; k < kPairs; ++k) pairs.push_back(Pair(k));
  const PivOptions options;
  const PairLoader load = [&](std::size_t k, cv::Mat* a, cv::Mat* b) {
    *a = pairs[k].a;
    *b = pairs[k].b;
  };
  for (int threads : {2, 3}) {
    std::vector<std::size_t> order;
    std::vector<PivField> fields;
    ProcessPairs(kPairs, load, options, {}, threads,
                 [&](std::size_t k, PivField&& field, const PivSummary& summary) {
                   order.push_back(k);
                   EXPECT_FALSE(summary.passes.empty());
                   fields.push_back(std::move(field));
                 });
    ASSERT_EQ(order.size(), kPairs) << threads << " threads";
    for (std::size_t k = 0; k < kPairs; ++k) {
      EXPECT_EQ(order[k], k);
      const PivField alone = ProcessPair(pairs[k].a, pairs[k].b, options);
      ASSERT_EQ(fields[k].size(), alone.size());
      EXPECT_EQ(fields[k].u, alone.u) << "pair " << k << ", " << threads << " threads";
      EXPECT_EQ(fields[k].v, alone.v) << "pair " << k << ", " << threads << " threads";
      EXPECT_EQ(fields[k].flag, alone.flag);
    }
  }
}

TEST(ProcessPairsTest, FailingPairStopsTheRunWithItsErrorAfterTheEarlierPairs) {
  const synth::ImagePair good = Pair(1);
  std::atomic<int> loads{0};
  const PairLoader load = [&](std::size_t k, cv::Mat* a, cv::Mat* b) {
    ++loads;
    if (k == 3) throw InputError("frame_0007.tif: cannot read");
    *a = good.a;
    *b = good.b;
  };
  std::vector<std::size_t> delivered;
  try {
    ProcessPairs(50, load, PivOptions{}, {}, 2,
                 [&](std::size_t k, PivField&&, const PivSummary&) { delivered.push_back(k); });
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_STREQ(e.what(), "frame_0007.tif: cannot read");
  }
  EXPECT_EQ(delivered, (std::vector<std::size_t>{0, 1, 2}));
  EXPECT_LE(loads.load(), 3 + 2 * 2 + 2) << "pairs after the failure were started";
}

TEST(ProcessPairsTest, CancelFromProgressStopsTheWorkers) {
  const synth::ImagePair good = Pair(1);
  const PairLoader load = [&](std::size_t, cv::Mat* a, cv::Mat* b) {
    *a = good.a;
    *b = good.b;
  };
  int delivered = 0;
  const ProgressCallback stop_after_two = [](const ProgressEvent& event) { return event.done < 2; };
  EXPECT_THROW(
      ProcessPairs(
          100, load, PivOptions{}, {}, 2,
          [&](std::size_t, PivField&&, const PivSummary&) { ++delivered; }, stop_after_two),
      Cancelled);
  EXPECT_EQ(delivered, 2);
}

TEST(ProcessPairsTest, InvalidOptionsNameTheField) {
  PivOptions options;
  options.passes[0].window = 4;
  try {
    ProcessPairs(
        2, [](std::size_t, cv::Mat*, cv::Mat*) {}, options, {}, 2,
        [](std::size_t, PivField&&, const PivSummary&) {});
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("passes[0].window = 4"), std::string::npos) << e.what();
  }
}

std::string InputErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "no error";
}

TEST(PairFilesTest, FilesComeInPairsOrFromOneSequence) {
  using Files = std::vector<std::pair<std::string, std::string>>;
  EXPECT_EQ(PairFiles({"a1", "b1", "a2", "b2"}, ""), (Files{{"a1", "b1"}, {"a2", "b2"}}));
  EXPECT_EQ(InputErrorOf([] {
              PairFiles({"a1", "b1", "a2"}, "");
            }),
            "piv: give image pairs as A B [A2 B2 ...] (an even number of files), or --sequence");
  EXPECT_EQ(InputErrorOf([] { PairFiles({}, ""); }),
            "piv: give image pairs as A B [A2 B2 ...] (an even number of files), or --sequence");
  EXPECT_EQ(InputErrorOf([] {
              PairFiles({"a1", "b1"}, "frame_%05d.png");
            }),
            "piv: give either image files or --sequence, not both");
}

TEST(ReadPairFilesTest, NamesTheFileThatIsSmallerThanTheFirstWindow) {
  const auto dir = std::filesystem::temp_directory_path() / "chutelab_piv_pair_files";
  std::filesystem::create_directories(dir);
  const std::string large = (dir / "large.png").string(), small = (dir / "small.png").string();
  ASSERT_TRUE(cv::imwrite(large, Pair(1).a));
  ASSERT_TRUE(cv::imwrite(small, cv::Mat(20, 24, CV_8UC1, cv::Scalar(7))));
  const PairLoader load = ReadPairFiles({{large, large}, {small, small}}, {}, "mask", PivOptions{});
  cv::Mat a, b;
  load(0, &a, &b);
  EXPECT_EQ(a.size(), cv::Size(128, 96));
  EXPECT_EQ(InputErrorOf([&] { load(1, &a, &b); }),
            small + ": image 24x20 px is smaller than the window of piv.passes[0].window = 32");
  std::filesystem::remove_all(dir);
}

// --sequence of one container file (here a multi-page TIFF; .cine and .mraw go the same way):
// pairs of its frames, named "stack.tif[frame i]", read from it.
TEST(ReadPairFilesTest, ReadsTheFramesOfAContainerSequence) {
  const auto dir = std::filesystem::temp_directory_path() / "chutelab_piv_container";
  std::filesystem::create_directories(dir);
  const std::string stack = (dir / "stack.tif").string();
  const std::vector<cv::Mat> frames = {Pair(1).a, Pair(1).b, Pair(2).a, Pair(2).b};
  WriteMultipageTiff(stack, frames);
  const auto pairs = PairFiles({}, stack, Pairing::kAb);
  ASSERT_EQ(pairs.size(), 2u);
  EXPECT_EQ(pairs[1].first, stack + "[frame 2]");
  const PairLoader load = ReadPairFiles(pairs, {}, "mask", PivOptions{});
  cv::Mat a, b;
  load(1, &a, &b);
  EXPECT_EQ(cv::countNonZero(a != frames[2]), 0);
  EXPECT_EQ(cv::countNonZero(b != frames[3]), 0);
  std::filesystem::remove_all(dir);
}

// Double-frame images (A above B, or A left of B): each image is one pair, its halves the same
// pixels as the two frames written apart, from files and from a stack's frames; a split with
// sliding pairs, or across an odd size, is refused.
TEST(ReadPairFilesTest, DoubleFrameImagesSplitIntoTheirPair) {
  const auto dir = std::filesystem::temp_directory_path() / "chutelab_piv_double_frame";
  std::filesystem::create_directories(dir);
  const synth::ImagePair one = Pair(1), two = Pair(2);
  cv::Mat vertical, horizontal, vertical2;
  cv::vconcat(one.a, one.b, vertical);
  cv::hconcat(one.a, one.b, horizontal);
  cv::vconcat(two.a, two.b, vertical2);
  const std::string v = (dir / "v.png").string(), h = (dir / "h.png").string();
  ASSERT_TRUE(cv::imwrite(v, vertical));
  ASSERT_TRUE(cv::imwrite(h, horizontal));
  using Files = std::vector<std::pair<std::string, std::string>>;
  const Files pairs = PairFiles({v}, "", Pairing::kAb, 0, -1, FrameSplit::kVertical);
  EXPECT_EQ(pairs, (Files{{v + "[A]", v + "[B]"}}));
  cv::Mat a, b;
  ReadPairFiles(pairs, {}, "mask", PivOptions{}, FrameSplit::kVertical)(0, &a, &b);
  EXPECT_EQ(cv::countNonZero(a != one.a), 0);
  EXPECT_EQ(cv::countNonZero(b != one.b), 0);
  ReadPairFiles(PairFiles({h}, "", Pairing::kAb, 0, -1, FrameSplit::kHorizontal), {}, "mask",
                PivOptions{}, FrameSplit::kHorizontal)(0, &a, &b);
  EXPECT_EQ(cv::countNonZero(a != one.a), 0);
  EXPECT_EQ(cv::countNonZero(b != one.b), 0);

  // A stack of double frames: every frame in [first, last] one pair.
  const std::string stack = (dir / "stack.tif").string();
  WriteMultipageTiff(stack, {vertical, vertical2, vertical});
  const Files from_stack = PairFiles({}, stack, Pairing::kAb, 1, 1, FrameSplit::kVertical);
  ASSERT_EQ(from_stack.size(), 1u);
  EXPECT_EQ(from_stack[0].second, stack + "[frame 1][B]");
  ReadPairFiles(from_stack, {}, "mask", PivOptions{}, FrameSplit::kVertical)(0, &a, &b);
  EXPECT_EQ(cv::countNonZero(a != two.a), 0);
  EXPECT_EQ(cv::countNonZero(b != two.b), 0);
  EXPECT_EQ(PairFiles({}, stack, Pairing::kAb, 0, -1, FrameSplit::kVertical).size(), 3u);

  EXPECT_NE(InputErrorOf([&] {
              PairFiles({v}, "", Pairing::kSliding, 0, -1, FrameSplit::kVertical);
            }).find("sliding pairs"),
            std::string::npos);
  const std::string odd = (dir / "odd.png").string();
  ASSERT_TRUE(cv::imwrite(odd, vertical(cv::Rect(0, 0, vertical.cols, vertical.rows - 1))));
  EXPECT_EQ(InputErrorOf([&] {
              ReadPairFiles(PairFiles({odd}, "", Pairing::kAb, 0, -1, FrameSplit::kVertical), {},
                            "mask", PivOptions{}, FrameSplit::kVertical)(0, &a, &b);
            }),
            odd +
                ": a double-frame image split vertically must have an even height (191 px): "
                "frames A and B are its halves");
  std::filesystem::remove_all(dir);
}

TEST(EnsembleAverageTest, MeanIsTheFieldCountedWhereValid) {
  PivField field;
  field.nx = 2;
  field.ny = 1;
  field.u = {1.5f, 0.0f};
  field.v = {-0.5f, 0.0f};
  field.peak_ratio = {3.0f, 0.0f};
  field.flag = {kValid, kInvalid};
  const FieldAverage average = EnsembleAverage(field, 4);
  EXPECT_EQ(average.mean_u, field.u);
  EXPECT_EQ(average.mean_v, field.v);
  EXPECT_EQ(average.std_u, (std::vector<float>{0, 0}));
  EXPECT_EQ(average.count, (std::vector<std::int32_t>{4, 0}));
  const PivField mean = MeanField(field, average);
  EXPECT_EQ(mean.u, field.u);
  EXPECT_EQ(mean.flag, (std::vector<std::uint8_t>{kValid, kInvalid}));
}

}  // namespace
}  // namespace chutelab::piv
