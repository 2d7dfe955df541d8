#include "chutelab/piv/sequence.h"

#include <fmt/format.h>

#include "chutelab/core/error.h"

namespace chutelab::piv {

std::vector<std::pair<std::size_t, std::size_t>> MakePairs(std::size_t frames, Pairing pairing,
                                                           long first, long last) {
  const long count = static_cast<long>(frames);
  if (last < 0) last = count - 1;
  if (first < 0 || first >= count || last >= count || last <= first) {
    throw InputError(fmt::format(
        "frame range [{}, {}] must hold at least two of the sequence's {} frames (0-based)", first,
        last, count));
  }
  std::vector<std::pair<std::size_t, std::size_t>> pairs;
  const long stride = pairing == Pairing::kAb ? 2 : 1;
  for (long f = first; f + 1 <= last; f += stride) {
    pairs.emplace_back(static_cast<std::size_t>(f), static_cast<std::size_t>(f + 1));
  }
  return pairs;
}

}  // namespace chutelab::piv
