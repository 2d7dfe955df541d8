#include "chutelab/core/limits.h"

#include <fmt/format.h>
#include <unistd.h>

#include <cmath>

namespace chutelab {

std::string RangeProblem(double value, double min, double max) {
  if (!std::isfinite(value)) return fmt::format("must be a finite number, got {}", value);
  if (value < min || value > max)
    return fmt::format("must be in [{}, {}], got {}", min, max, value);
  return {};
}

double PhysicalMemoryBytes() {
  const long pages = sysconf(_SC_PHYS_PAGES);
  const long page_size = sysconf(_SC_PAGE_SIZE);
  if (pages <= 0 || page_size <= 0) return 16.0 * (1 << 30);
  return static_cast<double>(pages) * static_cast<double>(page_size);
}

std::string SizeProblem(double count, std::size_t bytes_each) {
  if (!(count >= 0) || !std::isfinite(count))
    return fmt::format("{} elements is not a size", count);
  if (count > kMaxElements) {
    return fmt::format("{:.3g} elements: more than the {:.3g} one array may hold", count,
                       kMaxElements);
  }
  const double bytes = count * static_cast<double>(bytes_each);
  const double memory = PhysicalMemoryBytes();
  if (bytes > memory) {
    return fmt::format(
        "{:.3g} elements of {} bytes = {:.3g} GB: more than this machine's {:.3g} GB", count,
        bytes_each, bytes / 1e9, memory / 1e9);
  }
  return {};
}

}  // namespace chutelab
