// Which frames of a recorded sequence form the PIV pairs, and processing many pairs at once.
#pragma once

#include <cstddef>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "chutelab/core/config.h"
#include "chutelab/core/progress.h"
#include "chutelab/piv/piv.h"

namespace chutelab::piv {

// kAb: frames 1-2, 3-4, ... (double-frame cameras); kSliding: 1-2, 2-3, ... (time-resolved).
enum class Pairing { kAb, kSliding };
inline constexpr EnumNames<Pairing, 2> kPairingNames{
    {{"ab", Pairing::kAb}, {"sliding", Pairing::kSliding}}};

// Pairs of frame indices within [first, last] (0-based, inclusive; last < 0 = the final frame)
// of a sequence of `frames`. Throws InputError when the range is empty or holds fewer than two
// frames.
std::vector<std::pair<std::size_t, std::size_t>> MakePairs(std::size_t frames, Pairing pairing,
                                                           long first = 0, long last = -1);

// Double-frame images, as PIV cameras export them: one image holds frame A and frame B, A above
// B (kVertical) or A left of B (kHorizontal), each half the image.
enum class FrameSplit { kNone, kVertical, kHorizontal };
inline constexpr EnumNames<FrameSplit, 3> kFrameSplitNames{
    {{"none", FrameSplit::kNone},
     {"vertical", FrameSplit::kVertical},
     {"horizontal", FrameSplit::kHorizontal}}};

// The image files of each pair: `images` as A1 B1 [A2 B2 ...], or, with a `pattern` (a
// frame-number pattern or glob, ImageSequence::FromPattern), the pairs MakePairs forms from its
// frames. With a `split`, each image (or frame in [first, last]) is one pair, named
// "NAME[A]" and "NAME[B]". Throws InputError when both or neither are given, for an odd number
// of files, or for a split with sliding pairs.
std::vector<std::pair<std::string, std::string>> PairFiles(const std::vector<std::string>& images,
                                                           const std::string& pattern,
                                                           Pairing pairing = Pairing::kAb,
                                                           long first = 0, long last = -1,
                                                           FrameSplit split = FrameSplit::kNone);

// A loader that reads pair k's files and checks them, naming the files: as CheckPairInput does
// (with `mask`, named `mask_name`), and at least as large as `options`' first window. With a
// `split`, "NAME[A]" and "NAME[B]" are the halves of NAME (an odd size across the split is an
// InputError). It may be called from several threads at once.
PairLoader ReadPairFiles(std::vector<std::pair<std::string, std::string>> files, cv::Mat mask,
                         std::string mask_name, const PivOptions& options,
                         FrameSplit split = FrameSplit::kNone);

// Receives pair `index`'s field (as ProcessPair gives it) and its summary.
using FieldSink =
    std::function<void(std::size_t index, PivField&& field, const PivSummary& summary)>;

// Every pair's field, bit for bit what ProcessPair gives for it alone, with `threads` threads
// (>= 1) shared out over pairs: min(threads, pair_count) workers each load (`load`, called from
// the workers, for different pairs at once, so it must be thread-safe) and process whole pairs
// with threads / workers OpenMP threads. So decoding one pair overlaps the correlation of
// others, each worker keeps its buffers from pair to pair, and no OpenMP team waits between the
// parallel regions of a pair (with one thread per pair there is none). `sink` runs on the
// calling thread in pair order while the workers go on; at most 2 * workers fields wait for it.
// The first failing pair's exception (InputError naming the pair, or Cancelled from `progress`)
// is rethrown once the pairs before it are delivered.
void ProcessPairs(std::size_t pair_count, const PairLoader& load, const PivOptions& options,
                  const cv::Mat& mask, int threads, const FieldSink& sink,
                  const ProgressCallback& progress = {});

}  // namespace chutelab::piv
