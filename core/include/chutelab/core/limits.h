// Where a number enters chutelab (a config key, a camera file, a product attribute, a dataset
// shape), it is checked here: finite and in range, and sizes small enough to allocate.
//
//   if (auto problem = RangeProblem(dt_s, 1e-9, 1e3); !problem.empty()) node.Fail("dt_s", problem);
//   if (auto problem = SizeProblem(cells, sizeof(double)); !problem.empty()) ...
#pragma once

#include <cstddef>
#include <string>

namespace chutelab {

// "" when `value` is finite and min <= value <= max; else what is wrong ("must be a finite
// number, got nan", "must be in [1e-09, 1000], got 1e-320"), ready to follow a key's name.
std::string RangeProblem(double value, double min, double max);
inline bool IsFiniteInRange(double value, double min, double max) {
  return value >= min && value <= max;  // false for NaN
}

// The largest element count chutelab allocates for one array (2^31: every index fits an int).
inline constexpr double kMaxElements = 2147483648.0;
// "" when `count` elements of `bytes_each` bytes can be allocated: count finite, non-negative,
// at most kMaxElements, and the total within the machine's physical memory; else what is wrong
// ("10^9 x 8 bytes = 8 GB: more than this machine's 4 GB of memory").
std::string SizeProblem(double count, std::size_t bytes_each);
// The machine's physical memory in bytes (a fixed 16 GB when it cannot be read).
double PhysicalMemoryBytes();

}  // namespace chutelab
