// ProcessPairs: many pairs spread over threads give each pair's ProcessPair field, bit for bit,
// in pair order; a failing pair stops the run with its own error.
#include <gtest/gtest.h>

#include <atomic>
#include <stdexcept>

#include "chutelab/core/error.h"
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

}  // namespace
}  // namespace chutelab::piv
