// Which frames of a recorded sequence form the PIV pairs.
#pragma once

#include <cstddef>
#include <utility>
#include <vector>

#include "chutelab/core/config.h"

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

}  // namespace chutelab::piv
